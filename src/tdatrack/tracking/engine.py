"""Fast inference of the tracking step on the same network code.

``fuse_for_inference`` returns an eval-mode copy of a :class:`TCTrackNet` whose
Conv→BatchNorm pairs are folded into single convs and whose conv weights use the
channels-last layout, which oneDNN runs markedly faster on CPUs. The step itself
is ``TCTrackNet.step``: no second copy of the maths, outputs equal to float
rounding (tests check 1e-4).
"""

from __future__ import annotations

import copy

import torch
import torch.nn as nn

from ..models.network import TCTrackNet, TrackState


def _fold(conv: nn.Conv2d, bn: nn.BatchNorm2d) -> nn.Conv2d:
    """A conv equal to ``bn(conv(x))`` in eval mode."""
    fused = copy.deepcopy(conv)
    scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
    fused.weight = nn.Parameter((conv.weight * scale.reshape(-1, 1, 1, 1)).detach())
    bias = conv.bias if conv.bias is not None else torch.zeros_like(bn.running_mean)
    fused.bias = nn.Parameter(((bias - bn.running_mean) * scale + bn.bias).detach())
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


def fuse_for_inference(model: TCTrackNet, channels_last: bool = True) -> TCTrackNet:
    fused = copy.deepcopy(model).eval()
    with torch.no_grad():
        _fold_sequentials(fused)
        if channels_last:
            for m in fused.modules():
                if isinstance(m, nn.Conv2d) and m.weight.dim() == 4:
                    m.weight.data = m.weight.data.contiguous(memory_format=torch.channels_last)
            bb = fused.backbone
            for conv in (bb.temporalconv1, bb.temporalconv2):
                conv.weight.data = conv.weight.data.contiguous(memory_format=torch.channels_last)
    for p in fused.parameters():
        p.requires_grad_(False)
    return fused


class FastStep:
    """init/step of a fused copy of the network, inputs in channels-last."""

    def __init__(self, model: TCTrackNet, channels_last: bool | None = None):
        if channels_last is None:
            channels_last = next(model.parameters()).device.type == "cpu"
        self.channels_last = channels_last
        self.net = fuse_for_inference(model, channels_last)

    def _fmt(self, x: torch.Tensor) -> torch.Tensor:
        return x.contiguous(memory_format=torch.channels_last) if self.channels_last else x

    def init(self, z: torch.Tensor, x0: torch.Tensor) -> TrackState:
        zf = self.net.template_features(self._fmt(z))
        return self.net.init_state(zf, self._fmt(x0))

    def step(self, state: TrackState, x: torch.Tensor):
        return self.net.step(state, self._fmt(x))
