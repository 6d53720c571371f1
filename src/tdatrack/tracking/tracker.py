"""The online tracker: crop → network step → post-processing → box.

``Tracker.init(image, (x, y, w, h))`` / ``Tracker.track(image) -> (box, score)``,
the same API as the OpenCV peers in :mod:`tdatrack.tracking.peers`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np
import torch

from ..config import TrackConfig, override
from ..data.crop import channel_mean, context_size, get_subwindow
from ..devices import resolve_device as _resolve_device
from ..errors import TdaError
from ..geometry import Geometry, decode_loc
from ..models.checkpoint import build_model, load_checkpoint
from ..models.zoo import DEFAULT_TCTRACK, resolve_checkpoint
from .backend import Engine, as_engine
from .onnx_backend import OnnxEngine
from .refine import CenterRefiner
from .torch_backend import torch_engine, torch_input


def _validate_image(image: np.ndarray) -> np.ndarray:
    if not isinstance(image, np.ndarray) or image.ndim not in (2, 3) or image.size == 0:
        raise TdaError("image must be a non-empty HxW or HxWx3 uint8 array")
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    if image.shape[2] == 4:
        image = image[:, :, :3]
    if image.dtype != np.uint8:
        image = np.clip(image, 0, 255).astype(np.uint8)
    return image


def validate_box(box, image_shape, what: str = "init box") -> tuple[float, float, float, float]:
    try:
        x, y, w, h = (float(v) for v in box)
    except (TypeError, ValueError):
        raise TdaError(f"{what} must be four numbers x,y,w,h, got {box!r}") from None
    if not all(math.isfinite(v) for v in (x, y, w, h)):
        raise TdaError(f"{what} {box!r} has non-finite values")
    if w <= 0 or h <= 0:
        raise TdaError(f"{what} {x:g},{y:g},{w:g},{h:g} has non-positive size")
    ih, iw = image_shape[:2]
    if x >= iw or y >= ih or x + w <= 0 or y + h <= 0:
        raise TdaError(f"{what} {x:g},{y:g},{w:g},{h:g} lies outside the {iw}x{ih} image")
    return x, y, w, h


class Tracker:
    """TDA-Track / TCTrack online tracker around a :class:`TCTrackNet`."""

    def __init__(self, model=None, config: TrackConfig | None = None, device: str | torch.device | None = None,
                 fast: bool = True, exact: bool = False, *, engine: Engine | None = None,
                 geometry: Geometry | None = None, precision: str = "fp32"):
        """Without an ``engine``, the torch back-end of ``model``
        (:func:`~tdatrack.tracking.torch_backend.torch_engine`): ``fast``, the fused
        channels-last engine (default); ``exact``, the official op order, bit-identical to
        the official tracker (implies ``fast=False``); ``precision`` "fp32", or "bf16" for
        the fast engine in bfloat16 (AMX / AVX-512-BF16 CPUs, GPUs).

        ``engine``: the back-end that runs the network (a
        :class:`~tdatrack.tracking.backend.Engine`, e.g.
        :class:`~tdatrack.tracking.onnx_backend.OnnxEngine`); then no torch model is
        needed (one given is kept for reference only), and the ``geometry`` is the
        engine's unless given. :func:`tdatrack.load_tracker` builds either from a
        checkpoint or an export folder.
        """
        self.config = config or TrackConfig()
        if engine is None:
            if model is None:
                raise TdaError("Tracker needs a model or an engine")
            self.device = torch.device(device) if device is not None else next(model.parameters()).device
            model = model.to(self.device).eval()
            engine = torch_engine(model, fast=fast, exact=exact, precision=precision, device=self.device)
            geometry = engine.geometry
        else:
            self.device = torch.device(device) if device is not None else torch.device("cpu")
            engine = as_engine(engine, geometry or (model.geometry if model is not None else None), self.device)
            geometry = geometry or engine.geometry
        self.model = model
        self.engine: Engine = engine
        self.geometry: Geometry = geometry
        self.window = self.geometry.hanning().reshape(-1)
        self.state = None
        self.refiner: CenterRefiner | None = None
        self._zf0 = self._zavg = None  # first and averaged template features (track.template_rate)
        self.last: dict = {}
        self.timings: dict[str, float] = {}

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_checkpoint(cls, checkpoint: str | Path | None = None, device: str | None = None, fast: bool = True,
                        exact: bool = False, precision: str = "fp32", **track_overrides) -> "Tracker":
        """Load a project checkpoint of the TCTrack family (a path or the name of a shipped model;
        None: tda-tiny). :func:`~tdatrack.tracking.factory.load_tracker` takes either family.

        ``track_overrides`` replace tracking hyper-parameters, e.g. ``search={"penalty_k": 0.06}``.
        """
        path = resolve_checkpoint(checkpoint, default=DEFAULT_TCTRACK)
        state, cfg, _ = load_checkpoint(path)
        model = build_model(state, cfg, str(path))
        track = _override(cfg.track, track_overrides)
        device = resolve_device(device)
        return cls(model, track, device=device, fast=fast, exact=exact, precision=precision)

    @classmethod
    def from_onnx(cls, onnx_dir: str | Path, precision: str = "fp32", provider: str = "cpu",
                  threads: int | None = None, **track_overrides) -> "Tracker":
        """A tracker on an ONNX export folder (``tdatrack export``) run by ONNX Runtime;
        the tracking hyper-parameters come from the export's metadata."""
        engine = OnnxEngine(onnx_dir, precision=precision, provider=provider, threads=threads)
        track = _override(engine.config.track, track_overrides)
        return cls(None, track, engine=engine, geometry=engine.geometry)

    # ------------------------------------------------------------------ helpers
    def _to_tensor(self, crop: np.ndarray) -> torch.Tensor:
        """A crop as a torch tensor on the tracker's device, whatever the engine."""
        return torch_input(crop, self.device)

    def _input(self, crop: np.ndarray):
        """A crop as the engine's input."""
        return self.engine.prepare(crop)

    def _template_crop(self, image: np.ndarray, center, w: float, h: float) -> tuple[np.ndarray, int]:
        """The template crop of a w x h box at ``center`` (init's and the template update's), and
        the side of the image square it was cut from."""
        s_z = round(context_size(w, h, self.config.search.context_amount))
        return get_subwindow(image, center, self.geometry.exemplar_size, s_z, self.pad), s_z

    def _search_size(self, size, image_shape) -> float:
        c = self.config.search
        s_z = context_size(size[0], size[1], c.context_amount)
        if size[0] * size[1] > c.strict * image_shape[0] * image_shape[1]:
            s_z = self.s_z0
        return s_z

    # ------------------------------------------------------------------ API
    @torch.inference_mode()
    def init(self, image: np.ndarray, box) -> None:
        image = _validate_image(image)
        x, y, w, h = validate_box(box, image.shape)
        geo = self.geometry
        if self.config.search.init_center == "legacy":  # the official TCTrackTracker.init's pixel-index center
            self.center = np.array([x + (w - 1) / 2, y + (h - 1) / 2], dtype=np.float64)
        else:
            self.center = np.array([x + w / 2, y + h / 2], dtype=np.float64)
        self.size = np.array([w, h], dtype=np.float64)
        self.pad = channel_mean(image)
        z, self.s_z0 = self._template_crop(image, self.center, w, h)
        s_x = self.s_z0 * geo.instance_size / geo.exemplar_size
        x0 = get_subwindow(image, self.center, geo.instance_size, round(s_x), self.pad)
        zt, xt = self._input(z), self._input(x0)
        self.state = self.engine.init(zt, xt)
        self.image_shape = image.shape
        self.refiner = None
        r = self.config.refinement
        if r.move is not None:
            self.refiner = CenterRefiner(r.move, search=r.search, rate=r.template_rate, min_ncc=r.min_ncc)
            self.refiner.reset(image, self.center, self.size)
        self._zf0 = self._zavg = None
        if self.config.template.rate is not None:
            self._zf0 = self._zavg = _plain(self.state.zf)

    def update(self, image: np.ndarray) -> tuple[bool, tuple[float, float, float, float]]:
        """OpenCV's ``ok, box = tracker.update(frame)``: :meth:`track`, with ``ok`` False when
        the score is under ``track.lost_score`` (a low score nearly always means a lost
        target; a high one does not prove the target is kept)."""
        box, score = self.track(image)
        return bool(score >= self.config.lost_score), box

    @torch.inference_mode()
    def track(self, image: np.ndarray) -> tuple[tuple[float, float, float, float], float]:
        if self.state is None:
            raise TdaError("Tracker.track called before Tracker.init")
        image = _validate_image(image)
        self.timings = {"crop": 0.0, "network": 0.0, "post": 0.0}
        hyp = self._search(image, self.center, self.size)
        self.center, self.size, self.state = hyp.center, hyp.size, hyp.state
        self.last = hyp.maps
        box = hyp.box
        if self.refiner is not None:
            tr = time.perf_counter()
            refined = self.refiner.refine(image, hyp.center, hyp.size)
            if refined is not None:  # the reported box only: the next search starts from the network's
                (cx, cy), (w, h) = refined, hyp.size
                cx, cy = min(max(cx, 0.0), image.shape[1]), min(max(cy, 0.0), image.shape[0])  # as the network's
                box = (float(cx - w / 2), float(cy - h / 2), float(w), float(h))
            self.timings["refine"] = time.perf_counter() - tr
        if self._zf0 is not None and hyp.score >= self.config.template.min_score:
            tt = time.perf_counter()
            self._update_template(image, box)
            self.timings["template"] = time.perf_counter() - tt
        return box, hyp.score

    def _update_template(self, image: np.ndarray, box) -> None:
        """Blend the template features of ``box`` into the running average and correlate the
        next frames with the anchored mix of it and the first template (``track.template``)."""
        x, y, w, h = box
        zt = self._input(self._template_crop(image, (x + w / 2, y + h / 2), w, h)[0])
        zf = self.engine.template(zt)
        r, a = self.config.template.rate, self.config.template.weight
        self._zavg = (1 - r) * self._zavg + r * _plain(zf)
        self.state = dataclasses.replace(self.state, zf=(1 - a) * self._zf0 + a * self._zavg)

    def _search(self, image: np.ndarray, center: np.ndarray, size: np.ndarray) -> "_Hypothesis":
        """One network step with the search region at (center, size); changes nothing but the timings."""
        geo = self.geometry
        t0 = time.perf_counter()
        s_z = self._search_size(size, image.shape)
        scale_z = geo.exemplar_size / s_z
        s_x = s_z * geo.instance_size / geo.exemplar_size
        crop = get_subwindow(image, center, geo.instance_size, round(s_x), self.pad)
        xt = self._input(crop)
        t1 = time.perf_counter()
        out, state = self.engine.step(self.state, xt)
        cls = _numpy(out["cls"][0])
        cen = _numpy(out["cen"][0]).reshape(-1)
        loc = _numpy(out["loc"][0])
        t2 = time.perf_counter()
        hyp = self._postprocess(cls, cen, loc, scale_z, center, size, image.shape)
        hyp.state = state
        hyp.maps = {"cls": cls, "cen": cen.reshape(1, *cls.shape[1:]), "loc": loc, "crop": crop, "best": hyp.best}
        # seconds spent in each stage of this call (benchmarks read them)
        for k, v in (("crop", t1 - t0), ("network", t2 - t1), ("post", time.perf_counter() - t2)):
            self.timings[k] = self.timings.get(k, 0.0) + v
        return hyp

    def _postprocess(self, cls, cen, loc, scale_z, center, size, image_shape) -> "_Hypothesis":
        c = self.config.search
        pred = decode_loc(loc, self.geometry).T  # (4, S*S): dx, dy, w, h in crop pixels
        logits = cls.reshape(2, -1)
        e = np.exp(logits - logits.max(axis=0, keepdims=True))
        fg = e[1] / e.sum(axis=0)
        if c.score_mode == "legacy":
            soft = cen  # the official code mixes the raw logit in
        else:
            soft = 1.0 / (1.0 + np.exp(-cen))
        score = (fg * c.w2 + soft * c.w3) / 2

        def change(r):
            return np.maximum(r, 1.0 / (r + 1e-5))

        def sz(w, h):
            pad = (w + h) * 0.5
            return np.sqrt((w + pad) * (h + pad))

        s_c = change(sz(pred[2], pred[3]) / sz(size[0] * scale_z, size[1] * scale_z))
        r_c = change((size[0] / (size[1] + 1e-5)) / (pred[2] / (pred[3] + 1e-5)))
        penalty = np.exp(-(r_c * s_c - 1) * c.penalty_k)
        pscore = penalty * score * (1 - c.window_influence) + self.window * c.window_influence
        best = int(np.argmax(pscore))
        bbox = pred[:, best] / scale_z
        lr = penalty[best] * score[best] * c.lr
        if c.score_mode != "legacy":
            lr = float(np.clip(lr, 0.0, 1.0))
        cx = bbox[0] + center[0]
        cy = bbox[1] + center[1]
        width = size[0] * (1 - lr) + bbox[2] * lr
        height = size[1] * (1 - lr) + bbox[3] * lr
        ih, iw = image_shape[:2]
        cx = max(0.0, min(cx, iw))
        cy = max(0.0, min(cy, ih))
        width = max(c.min_size, min(width, iw))
        height = max(c.min_size, min(height, ih))
        box = (float(cx - width / 2), float(cy - height / 2), float(width), float(height))
        return _Hypothesis(box, float(score[best]), float(pscore[best]), best, np.array([cx, cy]),
                           np.array([width, height]))


@dataclasses.dataclass
class _Hypothesis:
    """What one search gives: the box, its score, the best penalised score and the next state."""

    box: tuple[float, float, float, float]
    score: float
    pscore: float
    best: int
    center: np.ndarray
    size: np.ndarray
    state: object = None
    maps: dict = dataclasses.field(default_factory=dict)


def _plain(a):
    """A state tensor as a torch tensor or NumPy array, so that template averages are plain
    arithmetic. An ONNX Runtime value is copied out: its ``numpy()`` is a view of memory the
    value frees when the state moves on."""
    return a if isinstance(a, (torch.Tensor, np.ndarray)) else np.array(a.numpy(), copy=True)


def _numpy(a) -> np.ndarray:
    if isinstance(a, np.ndarray):
        return a.astype(np.float32, copy=False)
    return a.float().cpu().numpy()


def _override(track: TrackConfig, overrides: dict) -> TrackConfig:
    """``track`` with ``{key: value}`` overrides (dotted keys under ``track``, e.g.
    ``"search.penalty_k"``, or a section's mapping, ``search={"penalty_k": 0.06}``; the old flat
    names with a DeprecatedKeyWarning), loaded as a YAML file's keys are: coerced, checked,
    unknown keys one-line errors."""
    return override(track, {k[len("track."):] if k.startswith("track.") else k: v for k, v in overrides.items()})


def resolve_device(device: str | None) -> str:
    """:func:`tdatrack.devices.resolve_device` (kept here for the callers of this name)."""
    return _resolve_device(device)
