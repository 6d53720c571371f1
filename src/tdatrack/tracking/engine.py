"""Fast inference of the tracking step on the same network code.

``fuse_for_inference`` returns an eval-mode copy of a :class:`TCTrackNet` whose
Conv→BatchNorm pairs are folded into single convs and whose conv weights use the
channels-last layout, which oneDNN runs markedly faster on CPUs. In float32 on the
CPU the large 3x3 and 5x5 convolutions then run as Winograd F(4x4, r x r)
(:mod:`.winograd`): less than half the multiplications, the same maths. The step
itself is ``TCTrackNet.step``: no second copy of the maths, outputs equal to float
rounding (tests check 1e-4).

With ``dtype=torch.bfloat16`` the convolutions (backbone, correlation adapters,
heads) run in bfloat16, which oneDNN maps to AMX / AVX-512-BF16 on CPUs that have
them; the temporal calibration, the descriptor windows, the transformer and the
raw outputs stay float32. Lossy: its accuracy change is measured by
``benchmarks/deploy_speed.py``.
"""

from __future__ import annotations

import copy
import types

import torch
import torch.nn as nn
import torch.nn.functional as F

from ..models.backbone import TemporalAdaptiveConv
from ..models.network import TCTrackNet, TrackState
from .winograd import WinogradConv2d, Workspace, conv_tile, grid_tile, winograd_tile


def _bn_affine(bn: nn.BatchNorm2d) -> tuple[torch.Tensor, torch.Tensor]:
    """``(scale, shift)`` with ``bn(y) == y * scale + shift`` per channel in eval mode."""
    scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
    return scale, bn.bias - bn.running_mean * scale


def _fold(conv: nn.Conv2d, bn: nn.BatchNorm2d) -> nn.Conv2d:
    """A conv equal to ``bn(conv(x))`` in eval mode."""
    fused = copy.deepcopy(conv)
    scale, shift = _bn_affine(bn)
    fused.weight = nn.Parameter((conv.weight * scale.reshape(-1, 1, 1, 1)).detach())
    bias = conv.bias if conv.bias is not None else torch.zeros_like(bn.running_mean)
    fused.bias = nn.Parameter((bias * scale + shift).detach())
    return fused


def _fold_sequentials(module: nn.Module) -> None:
    for child in module.children():
        if isinstance(child, nn.Sequential):
            items = list(child)
            for i in range(len(items) - 1):
                if isinstance(items[i], nn.Conv2d) and isinstance(items[i + 1], nn.BatchNorm2d):
                    child[i] = _fold(items[i], items[i + 1])
                    child[i + 1] = nn.Identity()
        _fold_sequentials(child)


def _lowp_temporal_forward(self, x: torch.Tensor, window: torch.Tensor | None = None):
    """TemporalAdaptiveConv.forward with the conv in the input's (low) precision and
    the descriptors / calibration in float32."""
    b, l, c, h, w = x.shape
    desc = x.mean(dim=(-2, -1), dtype=torch.float32)
    alpha, beta, new_window = self.calibration(desc, window)
    bias = self.frame_bias(beta)
    xs = (x * (1.0 + alpha).to(x.dtype)[..., None, None]).reshape(b * l, c, h, w)
    out = F.conv2d(xs, self.weight_lowp)
    return out + bias.to(out.dtype)[:, :, None, None], new_window


def _cast_input(module, args):
    return (args[0].to(module.weight.dtype),) + tuple(args[1:])


def _float_output(module, args, out):
    return out.float()


def lower_precision(net: TCTrackNet, dtype: torch.dtype) -> TCTrackNet:
    """Run the convolutions of a fused network in ``dtype`` (in place)."""
    bb, gr = net.backbone, net.grader
    with torch.no_grad():
        for seq in (bb.block1, bb.block2, bb.block3, bb.b_f1, gr.conv1, gr.conv2, gr.convloc, gr.convcls):
            seq.to(dtype)
        bb.b_f2.to(dtype)
        gr.cls1.to(dtype)
        gr.cls2.to(dtype)
        for conv in (bb.temporalconv1, bb.temporalconv2):
            conv.weight_lowp = conv.weight.detach().to(dtype)
            conv.forward = types.MethodType(_lowp_temporal_forward, conv)
    bb.block1[0].register_forward_pre_hook(_cast_input)
    for m in (gr.convloc, gr.convcls):
        m[0].register_forward_pre_hook(_cast_input)
    for m in (gr.conv1, gr.conv2, gr.convloc, gr.cls1, gr.cls2):
        m.register_forward_hook(_float_output)
    return net


def _fold_temporal(bb: nn.Module) -> None:
    """Fold the BatchNorm after each temporal-adaptive conv into it: the kernel and the
    bias scale per output channel and a constant remains, added after the per-frame
    bias (``out_shift``)."""
    for conv, owner, name in ((bb.temporalconv1, bb.b_f1, "0"), (bb.temporalconv2, bb, "b_f2")):
        scale, shift = _bn_affine(getattr(owner, name))
        conv.weight.data = conv.weight.data * scale.reshape(-1, 1, 1, 1)
        conv.bias.data = conv.bias.data * scale
        conv.out_shift = shift.detach().clone()
        setattr(owner, name, nn.Identity())


def use_winograd(net: nn.Module, tile: int | None = None, workspace: Workspace | None = None) -> Workspace:
    """Swap every conv that :mod:`.winograd` accepts for its Winograd form (in place,
    after folding); ``tile`` overrides the output tile. A max-pool that directly follows
    such a conv in a Sequential moves into it (``WinogradConv2d.pool``). The convs run
    one after the other and share one scratch :class:`.winograd.Workspace` (returned,
    to share it further)."""
    workspace = workspace if workspace is not None else Workspace()
    for module in list(net.modules()):
        if isinstance(module, TemporalAdaptiveConv):
            t = winograd_tile(module.weight.shape[-1], module.in_channels, module.out_channels)
            if t is not None:
                module.fast_conv = WinogradConv2d(module.weight, None, 0, tile or t, workspace)
        for name, child in module.named_children():
            if isinstance(child, nn.Conv2d) and (t := conv_tile(child)) is not None:
                setattr(module, name, WinogradConv2d.from_conv(child, tile or t, workspace))
        if isinstance(module, nn.Sequential):
            _absorb_pools(module)
    return workspace


def _absorb_pools(seq: nn.Sequential) -> None:
    items = list(seq)
    for i, conv in enumerate(items):
        if not isinstance(conv, WinogradConv2d):
            continue
        j = i + 1
        while j < len(items) and isinstance(items[j], nn.Identity):
            j += 1
        pool = items[j] if j < len(items) else None
        if (isinstance(pool, nn.MaxPool2d) and pool.padding in (0, (0, 0)) and pool.dilation in (1, (1, 1))
                and not pool.ceil_mode and not pool.return_indices
                and isinstance(pool.kernel_size, int) and isinstance(pool.stride, int)):
            conv.pool = (pool.kernel_size, pool.stride)
            seq[j] = nn.Identity()


def fuse_for_inference(model: TCTrackNet, channels_last: bool = True,
                       dtype: torch.dtype = torch.float32, winograd: bool | None = None) -> TCTrackNet:
    """``winograd``: None = on for float32 on the CPU (where it is faster than oneDNN's
    dense convs); the ONNX export passes False (runtimes bring their own kernels)."""
    fused = copy.deepcopy(model).eval()
    device = next(model.parameters()).device
    if winograd is None:
        winograd = device.type == "cpu" and dtype == torch.float32
    with torch.no_grad():
        _fold_sequentials(fused)
        _fold_temporal(fused.backbone)
        if winograd:
            ws = use_winograd(fused.backbone)
            # the towers run on the score grid: a smaller tile keeps their batched GEMM long
            d = fused.grader.convcls[0]
            tile = grid_tile(fused.hw[0], d.in_channels, d.out_channels)
            if tile is not None:
                use_winograd(fused.grader.convloc, tile, ws)
                use_winograd(fused.grader.convcls, tile, ws)
        if channels_last:
            for m in fused.modules():
                if isinstance(m, nn.Conv2d) and m.weight.dim() == 4:
                    m.weight.data = m.weight.data.contiguous(memory_format=torch.channels_last)
            bb = fused.backbone
            for conv in (bb.temporalconv1, bb.temporalconv2):
                conv.weight.data = conv.weight.data.contiguous(memory_format=torch.channels_last)
    for p in fused.parameters():
        p.requires_grad_(False)
    if dtype != torch.float32:
        lower_precision(fused, dtype)
    return fused


class FastStep:
    """init/step of a fused copy of the network, inputs in channels-last."""

    def __init__(self, model: TCTrackNet, channels_last: bool | None = None, dtype: torch.dtype = torch.float32,
                 winograd: bool | None = None):
        if channels_last is None:
            channels_last = next(model.parameters()).device.type == "cpu"
        self.channels_last = channels_last
        self.dtype = dtype
        self.net = fuse_for_inference(model, channels_last, dtype, winograd)

    def _fmt(self, x: torch.Tensor) -> torch.Tensor:
        return x.contiguous(memory_format=torch.channels_last) if self.channels_last else x

    def init(self, z: torch.Tensor, x0: torch.Tensor) -> TrackState:
        zf = self.net.template_features(self._fmt(z))
        return self.net.init_state(zf, self._fmt(x0))

    def template(self, z: torch.Tensor) -> torch.Tensor:
        """The template features of a crop, as the state holds them (``track.template_rate``)."""
        return self.net.template_features(self._fmt(z))

    def step(self, state: TrackState, x: torch.Tensor):
        return self.net.step(state, self._fmt(x))
