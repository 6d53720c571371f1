"""ONNX export of the tracking network with its temporal state as explicit graph I/O.

Two graphs, both batch 1 with static shapes (what TensorRT builds best):

* ``init.onnx`` (the template step): template crop ``z`` (1, 3, Z, Z) and the first
  search crop ``x0`` (1, 3, X, X) → the state ``zf, window1, window2, memory``.
* ``step.onnx`` (the per-frame step): search crop ``x`` and the state → the raw head
  maps ``cls, cen, loc``, the encoder output ``encoder_memory`` (M_t) and the next
  state ``next_window1, next_window2, next_memory``. ``zf`` is an input only: it
  never changes after init.

Both run :meth:`TCTrackNet.template_features`, :meth:`TCTrackNet.init_state` and
:meth:`TCTrackNet.step` themselves (BatchNorm folded, as the fast torch engine
does), so the legacy memory hand-over is inside the step graph. The depth-wise
correlation, whose kernel is the template feature map, has no convolution with a
runtime weight (which older TensorRT releases and some ONNX back-ends reject):

* ``xcorr="matmul"`` (default): the init graph turns the template features into
  banded matrices once (``correlation_kernel``, what depends on the template only),
  and the ``zf`` state holds them, shape (1, C, t*W, W-t+1); each step is one
  Gather and one batched MatMul.
* ``xcorr="taps"``: ``zf`` is the plain (1, C, t, t) feature map and each step sums
  t*t shifted slices (Slice/Mul/Add only).

Variants: ``*_fp16.onnx`` (float16 weights and maths, float32 I/O; for GPUs) and,
on request, ``step_int8.onnx`` (the backbone convolutions quantised to int8 QDQ by
ONNX Runtime from calibration frames). ``tdatrack-onnx.json`` records the format,
the tracker config, the geometry, the state shapes and every file.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import warnings
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn

from ..config import TrackConfig, TrackerConfig, to_dict
from ..errors import TdaError
from ..models.network import TCTrackNet, TrackState

META_FILE = "tdatrack-onnx.json"
FORMAT = "tdatrack-onnx"
VERSION = 1
DEFAULT_OPSET = 17

INIT_INPUTS = ("z", "x0")
STATE = ("zf", "window1", "window2", "memory")
STEP_INPUTS = ("x",) + STATE
RAW_OUTPUTS = ("cls", "cen", "loc", "encoder_memory")
NEXT_STATE = ("next_window1", "next_window2", "next_memory")
STEP_OUTPUTS = RAW_OUTPUTS + NEXT_STATE


def _require_onnx():
    try:
        import onnx  # noqa: F401
    except ImportError:
        raise TdaError("ONNX export needs the onnx package: pip install 'tdatrack[onnx]'") from None


XCORR_MODES = ("matmul", "taps")
INT8_SCOPES = ("spatial", "backbone", "all")


def template_state(net: TCTrackNet, zf: torch.Tensor) -> torch.Tensor:
    """What the ``zf`` state slot holds for ``net.xcorr``: the template features, or
    their correlation matrices (``matmul``)."""
    if net.xcorr == "matmul":
        from ..models.network import correlation_kernel

        return correlation_kernel(zf, net.geometry.search_feat)
    return zf


class InitGraph(nn.Module):
    """(z, x0) → state (zf, window1, window2, memory)."""

    def __init__(self, net: TCTrackNet):
        super().__init__()
        self.net = net

    def forward(self, z: torch.Tensor, x0: torch.Tensor):
        zf = template_state(self.net, self.net.template_features(z))
        st = self.net.init_state(zf, x0)
        return st.zf, st.window1, st.window2, st.memory


class StepGraph(nn.Module):
    """(x, zf, window1, window2, memory) → (cls, cen, loc, encoder_memory, next_window1, next_window2, next_memory)."""

    def __init__(self, net: TCTrackNet):
        super().__init__()
        self.net = net

    def forward(self, x, zf, window1, window2, memory):
        out, st = self.net.step(TrackState(zf, window1, window2, memory), x)
        return out["cls"], out["cen"], out["loc"], out["memory"], st.window1, st.window2, st.memory


def export_net(model: TCTrackNet, xcorr: str = "matmul") -> TCTrackNet:
    """The copy of ``model`` that gets exported: BN folded, NCHW, export-friendly correlation."""
    from ..tracking.engine import fuse_for_inference

    if xcorr not in XCORR_MODES:
        raise TdaError(f"--xcorr must be one of {', '.join(XCORR_MODES)}, got {xcorr!r}")
    net = fuse_for_inference(model.cpu().float(), channels_last=False, winograd=False)
    net.xcorr = xcorr
    return net


def state_shapes(model: TCTrackNet, batch: int = 1, xcorr: str = "matmul") -> dict[str, tuple[int, ...]]:
    """Shapes of the temporal state, derived from the config."""
    cfg, geo = model.cfg, model.geometry
    c = tuple(cfg.channels)
    t, w = geo.template_feat, geo.search_feat
    return {
        "zf": (batch, c[4], t * w, w - t + 1) if xcorr == "matmul" else (batch, c[4], t, t),
        "window1": (batch, 3, c[2]),
        "window2": (batch, 3, c[3]),
        "memory": (batch, geo.score_size ** 2, cfg.d_model),
    }


def example_inputs(model: TCTrackNet, seed: int = 0):
    """Dark random crops and the state they give (used for tracing and verification)."""
    geo = model.geometry
    g = torch.Generator().manual_seed(seed)
    z = torch.rand((1, 3, geo.exemplar_size, geo.exemplar_size), generator=g) * 60
    x0 = torch.rand((1, 3, geo.instance_size, geo.instance_size), generator=g) * 60
    x1 = torch.rand((1, 3, geo.instance_size, geo.instance_size), generator=g) * 60
    with torch.inference_mode():
        st = model.init_state(template_state(model, model.template_features(z)), x0)
    return z, x0, x1, st


def _torch_export(module: nn.Module, args: tuple, path: Path, inputs, outputs, opset: int) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notice, tracer warnings
        with torch.no_grad():
            torch.onnx.export(module, args, str(path), dynamo=False, opset_version=opset,
                              input_names=list(inputs), output_names=list(outputs), do_constant_folding=True)


# ----------------------------------------------------------------------------- float16

def to_float16(model_proto, keep_io_types: bool = True):
    """Float16 copy of a float32 ONNX model: weights, constants and casts become
    float16; with ``keep_io_types`` the graph inputs/outputs stay float32 behind Casts."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    m = onnx.ModelProto()
    m.CopyFrom(model_proto)
    g = m.graph
    F32, F16 = TensorProto.FLOAT, TensorProto.FLOAT16
    for init in g.initializer:
        if init.data_type == F32:
            init.CopyFrom(numpy_helper.from_array(numpy_helper.to_array(init).astype(np.float16), init.name))
    for node in g.node:
        for a in node.attribute:
            if node.op_type == "Constant" and a.name == "value" and a.t.data_type == F32:
                a.t.CopyFrom(numpy_helper.from_array(numpy_helper.to_array(a.t).astype(np.float16), a.t.name))
            elif node.op_type == "Cast" and a.name == "to" and a.i == F32:
                a.i = F16
            elif node.op_type == "ConstantOfShape" and a.name == "value" and a.t.data_type == F32:
                a.t.CopyFrom(numpy_helper.from_array(numpy_helper.to_array(a.t).astype(np.float16), a.t.name))
    del g.value_info[:]

    def rename_uses(old: str, new: str):
        for node in g.node:
            for i, name in enumerate(node.input):
                if name == old:
                    node.input[i] = new

    head, tail = [], []
    for inp in g.input:
        if inp.type.tensor_type.elem_type != F32:
            continue
        if keep_io_types:
            inner = inp.name + "__fp16"
            rename_uses(inp.name, inner)
            head.append(helper.make_node("Cast", [inp.name], [inner], to=F16, name=f"cast_in_{inp.name}"))
        else:
            inp.type.tensor_type.elem_type = F16
    for out in g.output:
        if out.type.tensor_type.elem_type != F32:
            continue
        if keep_io_types:
            inner = out.name + "__fp16"
            for node in g.node:
                for i, name in enumerate(node.output):
                    if name == out.name:
                        node.output[i] = inner
            rename_uses(out.name, inner)
            tail.append(helper.make_node("Cast", [inner], [out.name], to=F32, name=f"cast_out_{out.name}"))
        else:
            out.type.tensor_type.elem_type = F16
    nodes = head + list(g.node) + tail
    del g.node[:]
    g.node.extend(nodes)
    return m


# ----------------------------------------------------------------------------- int8

class _CalibReader:
    """ONNX Runtime calibration data reader over recorded step inputs."""

    def __init__(self, feeds: list[dict[str, np.ndarray]]):
        self._it = iter(feeds)

    def get_next(self):
        return next(self._it, None)

    def rewind(self):  # pragma: no cover - not used by minmax calibration
        pass


def calibration_feeds(model: TCTrackNet, track: TrackConfig, frames: list[np.ndarray], box,
                      xcorr: str = "matmul") -> list[dict]:
    """Step-graph inputs recorded while the float32 tracker follows ``box`` through ``frames``."""
    from ..tracking.tracker import Tracker

    feeds: list[dict] = []
    net = export_net(model, xcorr)
    tracker = Tracker(model, track, device="cpu", fast=False)

    class Recorder:
        def init(self, z, x0):
            return net.init_state(self.template(z), x0)

        def template(self, z):  # track.template_rate: the calibration follows the tracker's own template
            return template_state(net, net.template_features(z))

        def step(self, state, x):
            feeds.append({"x": x.numpy().copy(), **{k: v.numpy().copy() for k, v in zip(STATE, state.tensors())}})
            return net.step(state, x)

    tracker.engine = Recorder()
    tracker.init(frames[0], box)
    for f in frames[1:]:
        tracker.track(f)
    return feeds


def quantize_int8(fp32_path: Path, out_path: Path, feeds: list[dict], scope: str = "backbone") -> list[str]:
    """Static QDQ int8 quantisation (ONNX Runtime) of the Conv nodes in ``scope``,
    calibrated on ``feeds``: "spatial" (block1-3), "backbone" (+ the two temporal
    convs) or "all" (+ correlation adapters and heads). Returns the quantised node names."""
    import onnx

    try:
        from onnxruntime.quantization import CalibrationMethod, QuantFormat, QuantType, quantize_static
        from onnxruntime.quantization.shape_inference import quant_pre_process
    except ImportError:
        raise TdaError("int8 export needs onnxruntime: pip install 'tdatrack[onnx]'") from None
    if scope not in INT8_SCOPES:
        raise TdaError(f"int8 scope must be one of {', '.join(INT8_SCOPES)}, got {scope!r}")
    if not feeds:
        raise TdaError("int8 quantisation needs at least one calibration frame")
    pre = out_path.with_name(out_path.stem + ".pre.onnx")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        quant_pre_process(str(fp32_path), str(pre), skip_symbolic_shape=True)
    model = onnx.load(str(pre))
    def wanted(name: str) -> bool:
        if scope == "all":
            return True
        if scope == "spatial":
            return any(f"backbone/block{i}" in name for i in (1, 2, 3))
        return "backbone" in name

    # only 2-D convolutions: the temporal convs' (3,1,1) calibration convs on the pooled
    # descriptors are tiny and their outputs scale every channel (quantising them costs
    # accuracy and saves nothing)
    rank = {i.name: len(i.dims) for i in model.graph.initializer}
    nodes = [n.name for n in model.graph.node if n.op_type == "Conv" and wanted(n.name)
             and rank.get(n.input[1]) == 4]
    if not nodes:
        raise TdaError(f"int8 scope {scope!r} matched no convolution in {fp32_path.name}")
    try:
        quantize_static(str(pre), str(out_path), _CalibReader(feeds), quant_format=QuantFormat.QDQ,
                        activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8, per_channel=True,
                        op_types_to_quantize=["Conv"], nodes_to_quantize=nodes,
                        calibrate_method=CalibrationMethod.MinMax,
                        extra_options={"ActivationSymmetric": False, "WeightSymmetric": True})
    finally:
        pre.unlink(missing_ok=True)
    return nodes


# ----------------------------------------------------------------------------- export

def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _set_metadata(path: Path, props: dict[str, str]) -> None:
    import onnx

    m = onnx.load(str(path))
    del m.metadata_props[:]
    for k, v in props.items():
        entry = m.metadata_props.add()
        entry.key, entry.value = k, v
    m.producer_name = "tdatrack"
    onnx.save(m, str(path))


def export_onnx(model: TCTrackNet, track: TrackConfig | None, out_dir: str | Path, *, opset: int = DEFAULT_OPSET,
                fp16: bool = True, int8: bool = False, int8_scope: str = "backbone", xcorr: str = "matmul",
                calibration: tuple[list[np.ndarray], tuple] | None = None, source: str | None = None,
                verify: bool = True, log=None) -> dict:
    """Write the ONNX graphs and ``tdatrack-onnx.json`` into ``out_dir``; returns the metadata.

    ``calibration``: (frames, first-frame box) for int8; without it a synthetic
    sequence of dark frames is used (fine for speed, not for accuracy).
    """
    _require_onnx()
    from .. import __version__

    if opset < 17:
        raise TdaError(f"--opset must be at least 17 (LayerNormalization), got {opset}")
    track = track or TrackConfig()
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise TdaError(f"--out {out} exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    log = log or (lambda *_: None)
    model = model.eval()
    net = export_net(model, xcorr)
    geo = model.geometry
    z, x0, x1, st = example_inputs(net)
    files: dict[str, dict[str, str]] = {"fp32": {"init": "init.onnx", "step": "step.onnx"}}
    _torch_export(InitGraph(net), (z, x0), out / "init.onnx", INIT_INPUTS, STATE, opset)
    _torch_export(StepGraph(net), (x1, *st.tensors()), out / "step.onnx", STEP_INPUTS, STEP_OUTPUTS, opset)
    log(f"wrote {out / 'init.onnx'} and {out / 'step.onnx'}")
    if fp16:
        import onnx

        files["fp16"] = {}
        for kind in ("init", "step"):
            name = f"{kind}_fp16.onnx"
            onnx.save(to_float16(onnx.load(str(out / f"{kind}.onnx"))), str(out / name))
            files["fp16"][kind] = name
        log("wrote the float16 variant")
    int8_nodes: list[str] = []
    if int8:
        frames, box = calibration if calibration is not None else synthetic_calibration(geo)
        feeds = calibration_feeds(model, track, frames, box, xcorr)
        int8_nodes = quantize_int8(out / "step.onnx", out / "step_int8.onnx", feeds, int8_scope)
        files["int8"] = {"init": "init.onnx", "step": "step_int8.onnx"}
        log(f"wrote the int8 variant ({len(int8_nodes)} convolutions quantised, {len(feeds)} calibration frames)")
    shapes = state_shapes(model, xcorr=xcorr)
    meta = {
        "format": FORMAT,
        "version": VERSION,
        "opset": opset,
        "producer": {"tdatrack": __version__, "torch": torch.__version__},
        "source": source,
        "config": to_dict(TrackerConfig(model=model.cfg, track=track)),
        "geometry": dataclasses.asdict(geo),
        "inputs": {"init": {"z": [1, 3, geo.exemplar_size, geo.exemplar_size],
                            "x0": [1, 3, geo.instance_size, geo.instance_size]},
                   "step": {"x": [1, 3, geo.instance_size, geo.instance_size],
                            **{k: list(v) for k, v in shapes.items()}}},
        "outputs": {"init": {k: list(v) for k, v in shapes.items()},
                    "step": {"cls": [1, 2, geo.score_size, geo.score_size],
                             "cen": [1, 1, geo.score_size, geo.score_size],
                             "loc": [1, 4, geo.score_size, geo.score_size],
                             "encoder_memory": list(shapes["memory"]),
                             "next_window1": list(shapes["window1"]), "next_window2": list(shapes["window2"]),
                             "next_memory": list(shapes["memory"])}},
        "input_range": "BGR, 0-255, float32, NCHW, no normalisation",
        "xcorr": xcorr,
        "state_layout": {
            "zf": ("template features as banded correlation matrices [b, c, i*W + col, q] = f[b, c, i, col - q]"
                   if xcorr == "matmul" else "template features (B, C, t, t)"),
            "window1": "last 3 global-average descriptors of the temporalconv1 input, oldest first",
            "window2": "the same for temporalconv2",
            "memory": "temporal memory as the next encoder query reads it (legacy hand-over applied)",
        },
        "files": files,
        "int8": {"scope": int8_scope, "quantized_convs": len(int8_nodes)} if int8 else None,
    }
    props = {"tdatrack": json.dumps({k: meta[k] for k in ("format", "version", "config", "geometry")})}
    for variant in files.values():
        for name in set(variant.values()):
            _set_metadata(out / name, props)
    meta["sha256"] = {name: _sha256(out / name) for variant in files.values() for name in variant.values()}
    if verify:
        meta["verification"] = verify_export(model, out, files, xcorr)
        log("verified against torch: " + ", ".join(f"{k} {v:.2e}" for k, v in meta["verification"].items()))
    (out / META_FILE).write_text(json.dumps(meta, indent=1) + "\n")
    return meta


def synthetic_calibration(geo, n: int = 24, seed: int = 0):
    """A dark textured scene with a moving brighter target (for int8 calibration when
    no real frames are given)."""
    import cv2

    rng = np.random.default_rng(seed)
    h, w = 360, 640
    base = cv2.GaussianBlur(rng.integers(0, 60, (h, w, 3), dtype=np.uint8), (0, 0), 2)
    frames = []
    for i in range(n):
        img = np.roll(base, 2 * i, axis=1).copy()
        x, y = 300 + 3 * i, 160 + int(10 * np.sin(i / 4))
        cv2.rectangle(img, (x, y), (x + 40, y + 30), (90, 110, 140), -1)
        frames.append(img)
    return frames, (300.0, 160.0, 40.0, 30.0)


def _scaled_error(got: np.ndarray, ref: np.ndarray, floor: float) -> float:
    """Largest |got - ref| over ref's largest magnitude, that magnitude at least ``floor``."""
    return float(np.abs(got - ref).max() / max(np.abs(ref).max(), floor))


def verify_export(model: TCTrackNet, out: Path, files: dict, xcorr: str = "matmul") -> dict[str, float]:
    """|ORT - torch| of the float32 graphs on example inputs (init and two steps):
    largest difference of the raw outputs, relative to their largest magnitude where it
    passes 1 (an untrained regression reaches hundreds), and relative to the largest
    magnitude for the state (random-weight states reach 1e10)."""
    from .runtime import make_session

    z, x0, x1, _ = example_inputs(model, seed=1)
    init = make_session(out / files["fp32"]["init"], threads=0)
    step = make_session(out / files["fp32"]["step"], threads=0)
    errs: dict[str, float] = {}
    with torch.inference_mode():
        st = model.init_state(model.template_features(z), x0)
        zk = template_state(export_net(model, xcorr), st.zf)
    o = init.run(None, {"z": z.numpy(), "x0": x0.numpy()})
    for name, a, b in zip(STATE, o, (zk,) + st.tensors()[1:]):
        errs[f"init.{name}(rel)"] = _scaled_error(a, b.numpy(), 1e-12)
    ort_state = dict(zip(STATE, o))
    for t, x in enumerate((x1, x0)):
        with torch.inference_mode():
            ref, st = model.step(st, x)
        res = step.run(None, {"x": x.numpy(), **ort_state})
        got = dict(zip(STEP_OUTPUTS, res))
        for k, rk in (("cls", "cls"), ("cen", "cen"), ("loc", "loc"), ("encoder_memory", "memory")):
            # relative past 1: float32 keeps ~7 digits of a large loc
            errs[f"step.{k}"] = max(errs.get(f"step.{k}", 0.0), _scaled_error(got[k], ref[rk].numpy(), 1.0))
        ort_state = {"zf": ort_state["zf"], "window1": got["next_window1"], "window2": got["next_window2"],
                     "memory": got["next_memory"]}
    worst = max(errs[k] for k in ("step.cls", "step.cen", "step.loc", "step.encoder_memory"))
    if worst > 1e-3:
        raise TdaError(f"exported graph disagrees with torch: max raw-output difference {worst:.2e} (relative past 1)")
    return errs
