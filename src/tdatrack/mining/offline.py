"""Offline association (``--association offline``): the whole video's detections → trajectories.

Mining is not tracking: every frame's detections are there before the first trajectory is
needed, forwards and backwards. Where the online associator (``association``) must decide at
each frame whether a detection is an object — and so needs a confident one to start a track —
this one decides per *track*, once it has seen all of it:

1. **tracklets** (:meth:`OfflineAssociator.update`, one frame at a time): every detection above
   a low floor (``min_score``) is linked to the tracklet whose constant-velocity prediction
   (an alpha-beta filter on the center, in camera-stabilised coordinates) lies within ``gate``
   box widths / heights (``first_gate`` while its velocity is unknown), growing by
   ``gate_growth`` per missed frame, with a similar size: one Hungarian matching a frame, the
   tracklets with ``min_hits`` detections first, then the younger ones; leftovers start new
   ones. A tracklet may skip up to ``tracklet_gap`` frames. The gates widen with the
   detector's jitter (``gate_spread`` x the median offset of recent matches). Scores only break
   ties (``score_weight``): a run of consistent detections is a tracklet however low they are,
   and a tracklet of fewer than ``min_hits`` is dropped (clutter is not consistent);
2. **global linking** (:func:`link`): the tracklets are joined end to start across gaps of up to
   ``link_gap`` frames (or overlaps of ``link_overlap``) — one min-cost matching over all
   (end, start) pairs, ``link_rounds`` times so that chains form and their fits improve. A
   pair's cost (:func:`link_costs`) is the negative log-likelihood of its motion error — each
   side's least-squares line through its last / first ``link_fit`` detections carried over
   the gap, the mean of the two misses, in object sizes (``link_unit``: each side's larger of
   its end size and its tracklet's median, so that an end half hidden behind an occluder is
   not measured in its sliver), against a spread growing with the gap (``link_distance`` +
   ``link_growth`` x gap is 3 spreads, the gate) — plus ``size_weight`` x |log size ratio| of
   the end sizes (``link_junction``), ``appearance_weight`` x the appearance
   distance of the two ends (:func:`describe_boxes`: 4 x 4 cells of gray, normalised, whose
   dot product is an NCC, and the chromaticity) and, for each side, ``link_evidence`` x
   -log(1 - exp(-n / 10)) of its n detections (a few-detection piece may be clutter: it does
   not take a long track's continuation at equal motion cost);
3. **the track's confidence** (:func:`confidence`), of the whole chain: its detections
   (1 - exp(-n / 10)), their mean score (square root), the smoothness of its motion
   (the detections' median distance from the smoothed path, in sizes) and the consistency of
   its appearance (mean NCC of its detections with their mean). Kept: at least
   ``min_detections`` detections, a fraction ``min_density`` of its span detected (a sparser
   chain is split at its longest gap and its parts judged alone), a confidence of at least
   ``min_confidence``, and not a duplicate of a longer kept track (:func:`drop_duplicates`);
4. **trajectories** (:func:`build_trajectory`): the detections' states (center, log size) under
   a running median of 3 (a stray box is an outlier, not a wiggle), interpolated across gaps,
   grown at each end by up to ``extrapolate`` frames (``trajectories.extrapolate_ends``),
   Gaussian-smoothed over time, back in image coordinates, clipped and filtered.

The camera's translation comes from phase correlation of each frame with the previous one,
shrunk to 160 px (:class:`CameraShift`); a weak peak (under ``camera_rel_response`` x the
median of the last 30: the content changed, objects left, a light switched) is no measurement,
and the camera goes on as it last moved (``camera_hold``) -- a false shift would move every
prediction at once and swap neighbours. One integer-factor shrink of the frame to about 320 px
serves it and the appearance (a summed-area table, :func:`integral`). No LK pass: it runs at
over a thousand 640x360 frames a second with 20 objects on 2 cores (docs/mining.md, Speed).

A box within ``edge_px`` of the image border is cut off by it (an object entering or leaving):
its size is not the object's, so neither the tracklets' size gate nor the links' size ratio
compares it.

Every frame of a trajectory has a provenance (:data:`SOURCES`): ``detected`` (a detection of
the chain), ``interpolated`` (inside a gap), ``extrapolated`` (beyond its first or last
detection); ``gapfill`` turns agreeing single-object-tracker passes across a gap into
``tracked``. Training keeps only the *trusted* frames (:func:`trusted`): detected, or tracked
with the forward and backward passes agreeing.

The defaults were chosen on scenes 1-40 of benchmarks/mining.py (validation), with two
detectors — the project's night failure model and the independent one of
``simulated.NoiseModel`` — and are reported on held-out scenes from 41 on (docs/mining.md, which
also says where they fall short of the acceptance box).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import NamedTuple

import cv2
import numpy as np
from scipy.ndimage import gaussian_filter1d, median_filter
from scipy.optimize import linear_sum_assignment

from ..boxes import iou_rows, iou_xywh, xyxy_to_xywh
from ..errors import TdaError
from .association import linear_assignment
from .detections import Detections
from .trajectories import Trajectory, extrapolate_ends, gauss_smooth

DETECTED, TRACKED, INTERPOLATED, EXTRAPOLATED = 0, 1, 2, 3
SOURCES = ("detected", "tracked", "interpolated", "extrapolated")
SOURCE_LETTERS = "dtie"  # the per-frame provenance strings of a mining part (parts/<video>.json)

PATCH = 4  # side of the appearance grid (PATCH x PATCH cells of a box)
# a track of n detections is that much evidence of an object: 1 - exp(-n / EVIDENCE_DETECTIONS),
# in its confidence and (as its -log) in the links it makes
EVIDENCE_DETECTIONS = 10.0
_BIG = 1e6


@dataclass
class OfflineConfig:
    min_score: float = 0.05  # detections below are ignored
    # (1) tracklets
    gate: float = 0.4  # max center offset from the prediction, in box widths / heights, one frame on
    gate_growth: float = 0.1  # added per missed frame
    first_gate: float = 0.6  # the gate of a tracklet of one detection (its velocity is not known yet)
    # the gates adapt to the detector's jitter: at least gate_spread x the median offset of the
    # last detections matched to grown tracklets (a jittery detector widens them, 0: off)
    gate_spread: float = 2.6
    min_unit: float = 6.0  # px: the width and height offsets are measured in are at least this
    max_size_ratio: float = 1.8  # sqrt-area ratio of a detection to its tracklet's size
    tracklet_gap: int = 4  # missed frames a tracklet may bridge
    alpha: float = 0.6  # alpha-beta filter gains (position, velocity) on the center
    beta: float = 0.2
    size_gain: float = 0.5  # the tracklet's log size follows its detections by this much
    min_hits: int = 3  # detections a tracklet needs to be linked (and choose first)
    score_weight: float = 0.1  # of (1 - score) in a match's cost: scores break ties, they decide nothing
    # camera translation between frames by phase correlation of small gray frames: tracklets,
    # links and gaps live in camera-stabilised coordinates (a UAV's jerk moves the whole image)
    camera: bool = True
    camera_side: int = 160  # phase correlation runs at this longest side or under; the appearance at twice it
    camera_min_response: float = 0.1  # weaker peaks are no measurement ...
    camera_rel_response: float = 0.35  # ... nor those under this x the median of the last 30
    camera_hold: bool = True  # no measurement: the camera moves as it last did (False: it stands still)
    # a box within edge_px of the image border is cut off by it: its size is not compared with
    # its tracklet's (tracklets) or the other end's (links) (-1: off)
    edge_px: float = 1.0
    # (2) global linking
    link_gap: int = 90  # max frames between linked tracklets (a hidden object comes back)
    link_overlap: int = 5  # frames a later tracklet may start before an earlier one ends (the shorter drops them)
    link_distance: float = 2.0  # motion gate (3 spreads), object sizes, at a 1-frame gap ...
    link_growth: float = 0.1  # ... growing by this per frame of gap
    link_size_ratio: float = 3.0  # sqrt-area ratio of the two ends (a half-hidden end is smaller) ...
    size_weight: float = 1.0  # ... and its cost: this x |log ratio|
    link_fit: int = 10  # detections each end's line is fitted to
    link_error: str = "mean"  # the motion error of a pair: the mean of its two extrapolations' ("min": the better)
    link_rounds: int = 3
    appearance_weight: float = 1.5  # of the appearance distance (0..1) in a link's cost
    # the unit of a link's motion error: "whole", each side's typical size (the larger of its end's
    # and its whole tracklet's median: an end half hidden behind an occluder is a sliver whose
    # center moved with the hidden part, not a smaller object); "end": the end sizes alone
    link_unit: str = "whole"
    # the end sizes a link compares (ratio and cost) and the unit starts from: the median of the
    # last / first link_junction detections (0: of link_fit, as the motion lines; 3 was tried on
    # validation and not kept)
    link_junction: int = 0
    # evidence: each side pays link_evidence x -log(1 - exp(-n / 10)) for its n detections (the
    # detection term of :func:`confidence`): a few-detection tracklet, which may be clutter or a
    # fragment of another object, does not take a long track's continuation at the same motion
    # cost (0: off)
    link_evidence: float = 1.0
    max_appearance: float = 1.0  # pairs further apart in appearance are not linked (1: no limit)
    # crossings (:func:`resolve_crossings`): where two tracklets' boxes overlap (IoU ≥
    # crossing_iou) frame by frame, which continuation is whose is decided by the whole
    # approach and departure (each side's line fit over the contact, as a link), not by the
    # nearest detection at the contact; a side needs crossing_min detections (0: off)
    crossing_iou: float = 0.4
    crossing_min: int = 5
    # (3) which tracks are kept
    min_detections: int = 5
    min_density: float = 0.3  # detections / span
    min_confidence: float = 0.1
    # a track whose detections sit on a longer kept track's (IoU ≥ duplicate_iou) in at least
    # duplicate_frac of its frames is the same object twice (a duplicate box: NMS residue, a body
    # and its shadow): dropped (duplicate_frac > 1: off)
    duplicate_iou: float = 0.5
    duplicate_frac: float = 0.5
    # (4) trajectories
    max_gap: int = 60  # longer gaps inside a chain (links up to link_gap) are holes: not interpolated
    extrapolate: int = 10
    smooth_sigma: float = 1.5
    median: int = 3  # running median over the detections' states (1: off)
    min_length: int = 10
    min_area: float = 16.0
    max_area_frac: float = 0.5
    aspect: tuple[float, float] = (0.1, 10.0)  # w / h limits (a half-hidden object is a thin sliver)

    def __post_init__(self):
        if self.min_hits < 1 or self.tracklet_gap < 0 or self.link_gap < 0:
            raise TdaError("min_hits must be ≥ 1, tracklet_gap and link_gap ≥ 0")
        if self.link_unit not in ("whole", "end"):
            raise TdaError(f"OfflineConfig.link_unit must be 'whole' or 'end', got {self.link_unit!r}")
        if self.link_junction < 0:
            raise TdaError(f"OfflineConfig.link_junction must be ≥ 0, got {self.link_junction}")
        if self.link_evidence < 0:
            raise TdaError(f"OfflineConfig.link_evidence must be ≥ 0, got {self.link_evidence}")


# ----------------------------------------------------------------------------- appearance


def reduce(image: np.ndarray, side: int) -> tuple[np.ndarray, int]:
    """The image shrunk by the smallest integer factor that brings its longest side to ``side``
    or under (area averaging: OpenCV's fast path for integer factors), and that factor."""
    H, W = image.shape[:2]
    f = max(1, int(np.ceil(max(H, W) / side)))
    if f == 1:
        return image, 1
    return cv2.resize(image, (max(1, W // f), max(1, H // f)), interpolation=cv2.INTER_AREA), f


def integral(image: np.ndarray) -> np.ndarray:
    """The summed-area table of an image, (H + 1, W + 1, channels) int: every box mean below is
    four look-ups in it (one pass over the frame serves the appearance and the camera)."""
    I = cv2.integral(image)
    return I if I.ndim == 3 else I[..., None]


def block_means(I: np.ndarray, ys: np.ndarray, xs: np.ndarray) -> np.ndarray:
    """Means over the cells of grids: ``ys`` (..., ny + 1) and ``xs`` (..., nx + 1) integer cell
    edges (batch dimensions alike) → (..., ny, nx, channels); empty cells 0."""
    S = I[ys[..., :, None], xs[..., None, :]].astype(np.float64)  # (..., ny + 1, nx + 1, C)
    sums = S[..., 1:, 1:, :] - S[..., :-1, 1:, :] - S[..., 1:, :-1, :] + S[..., :-1, :-1, :]
    area = (np.diff(ys, axis=-1)[..., :, None] * np.diff(xs, axis=-1)[..., None, :])[..., None]
    return np.where(area > 0, sums / np.maximum(area, 1), 0.0)


def describe_boxes(image: np.ndarray | None, xywh: np.ndarray, table: np.ndarray | None = None,
                   factor: int = 1) -> np.ndarray:
    """Appearance of each box (N, PATCH² + 2): the mean gray of its PATCH x PATCH cells, minus
    their mean, unit norm (dot products are NCCs), then its chromaticity (b, g over b + g + r).
    Rows of zeros without an image or for a box outside it. ``table``: the :func:`integral` of
    the image shrunk ``factor`` times, when it is already there."""
    out = np.zeros((len(xywh), PATCH * PATCH + 2), np.float32)
    if (image is None and table is None) or not len(xywh):
        return out
    I = integral(image) if table is None else table
    xywh = np.asarray(xywh, np.float64) / factor
    H, W = I.shape[0] - 1, I.shape[1] - 1
    x1, y1 = np.clip(xywh[:, 0], 0, W), np.clip(xywh[:, 1], 0, H)
    x2, y2 = np.clip(xywh[:, 0] + xywh[:, 2], 0, W), np.clip(xywh[:, 1] + xywh[:, 3], 0, H)
    u = np.linspace(0, 1, PATCH + 1)
    xs = np.round(x1[:, None] + (x2 - x1)[:, None] * u).astype(np.int64)
    ys = np.round(y1[:, None] + (y2 - y1)[:, None] * u).astype(np.int64)
    cells = block_means(I, ys, xs).reshape(len(xywh), PATCH * PATCH, -1)  # (N, P², C)
    color = cells.shape[-1] >= 3
    g = cells[..., :3].mean(-1) if color else cells[..., 0]
    g = g - g.mean(1, keepdims=True)
    n = np.sqrt((g * g).sum(1, keepdims=True))
    ok = ((x2 - x1) >= 1) & ((y2 - y1) >= 1)
    out[:, :PATCH * PATCH] = np.where((n > 1e-3) & ok[:, None], g / np.maximum(n, 1e-3), 0)
    if color:
        tot = cells[..., :3].sum(1)
        out[:, -2:] = np.where(ok[:, None], tot[:, :2] / (tot.sum(1, keepdims=True) + 1e-3), 0)
    return out


def appearance_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n, m) distances in [0, 1] between descriptor rows: (1 - NCC) / 2 of the patches plus 4 x
    the chromaticity difference, capped at 1; 0.5 where either side has no patch."""
    P = PATCH * PATCH
    ncc = a[:, :P] @ b[:, :P].T
    d = (1 - ncc) / 2 + 4 * np.linalg.norm(a[:, None, P:] - b[None, :, P:], axis=-1)
    none = (np.abs(a[:, :P]).sum(1)[:, None] == 0) | (np.abs(b[:, :P]).sum(1)[None, :] == 0)
    return np.where(none, 0.5, np.minimum(d, 1.0))


def _mean_descriptor(d: np.ndarray) -> np.ndarray:
    """The mean of descriptor rows, its patch renormalised (rows without a patch left out)."""
    P = PATCH * PATCH
    have = np.abs(d[:, :P]).sum(1) > 0
    if not have.any():
        return np.zeros(d.shape[1], np.float32)
    m = d[have].mean(0)
    n = np.linalg.norm(m[:P])
    if n > 1e-6:
        m[:P] /= n
    return m.astype(np.float32)


# ----------------------------------------------------------------------------- camera


class CameraShift:
    """The camera's translation from frame to frame: phase correlation (``cv2.phaseCorrelate``,
    a Hanning window) of gray frames downscaled to ``side`` pixels on their longest side. The
    cumulative offset of frame t, ``offsets[t]``, is where frame 0's content has moved to.

    A peak weaker than ``min_response``, or than ``rel_response`` x the median response of the
    last ``history`` frames, is no measurement (a frame whose content changed -- objects leaving,
    a light switching -- gives a weak peak somewhere else): the camera is taken to move as it did
    at the last measured frame (a pan goes on; a still camera stays still)."""

    def __init__(self, side: int = 160, min_response: float = 0.1, rel_response: float = 0.35,
                 history: int = 30, hold: bool = True):
        self.side, self.min_response, self.rel_response = side, min_response, rel_response
        self.prev = None
        self.offset = np.zeros(2)
        self.offsets: list[np.ndarray] = []
        self.step = np.zeros(2)  # the last measured frame-to-frame shift
        self.responses: deque[float] = deque(maxlen=history)  # the last peaks' responses
        self.hold = hold

    def update(self, image: np.ndarray | None, reduced: tuple[np.ndarray, int] | None = None) -> np.ndarray:
        """The cumulative offset of the next frame; ``reduced``: the frame already shrunk to at most
        twice ``side`` (:func:`reduce`) and its factor."""
        d = np.zeros(2)
        if image is not None or reduced is not None:
            small, f = reduced if reduced is not None else reduce(image, 2 * self.side)
            if small.ndim == 3:
                small = cv2.cvtColor(small, cv2.COLOR_BGR2GRAY)
            h, w = small.shape[:2]
            if max(h, w) > self.side:  # a linear halving: the mean of 2 x 2 pixels
                small = cv2.resize(small, (w // 2, h // 2), interpolation=cv2.INTER_LINEAR)
                f *= 2 * np.array([w / (w // 2 * 2), h / (h // 2 * 2)])
            else:
                f = f * np.ones(2)
            g = small.astype(np.float32)
            size = (g.shape[1], g.shape[0])
            if self.prev is not None and self.prev.shape == g.shape:
                (dx, dy), r = cv2.phaseCorrelate(self.prev, g, self._win)
                typical = float(np.median(self.responses)) if self.responses else 0.0
                self.responses.append(float(r))
                if r >= max(self.min_response, self.rel_response * typical):
                    self.step = np.array([dx, dy]) * f
                elif not self.hold:
                    self.step = np.zeros(2)
                d = self.step
            else:
                self._win = cv2.createHanningWindow(size, cv2.CV_32F)
            self.prev = g
        self.offset = self.offset + d
        self.offsets.append(self.offset.copy())
        return self.offset

    def matrices(self, n: int) -> np.ndarray:
        """(n, 3, 3) stabilised → image transforms (translations) of the first n frames."""
        off = np.zeros((n, 2))
        k = min(n, len(self.offsets))
        if k:
            off[:k] = np.asarray(self.offsets[:k])
            off[k:] = off[k - 1]
        M = np.tile(np.eye(3), (n, 1, 1))
        M[:, :2, 2] = off
        return M


# ----------------------------------------------------------------------------- tracks


@dataclass
class OfflineTrack:
    """A chain of detections (one a frame, frames increasing)."""

    frames: np.ndarray  # (n,) int
    boxes: np.ndarray  # (n, 4) x, y, w, h
    scores: np.ndarray  # (n,)
    labels: np.ndarray  # (n,) int
    desc: np.ndarray  # (n, D) appearance
    pieces: int = 1  # tracklets linked into it
    confidence: float = 0.0
    features: dict = field(default_factory=dict)
    # (n,) bool: the box touches the image's border (the object is cut off there: its box is
    # not its size); None: not known (no image)
    edge: np.ndarray | None = None

    def __post_init__(self):
        if self.edge is None:
            self.edge = np.zeros(len(self.frames), bool)

    def __len__(self) -> int:
        return len(self.frames)

    @property
    def label(self) -> int:
        if not len(self.labels):
            return -1
        u, first, inv = np.unique(self.labels, return_index=True, return_inverse=True)
        sums = np.bincount(inv.ravel(), weights=self.scores, minlength=len(u))
        order = np.argsort(first)  # ties: the label seen first
        return int(u[order][int(np.argmax(sums[order]))])

    def concat(self, other: OfflineTrack) -> OfflineTrack:
        """This track continued by ``other`` (later); where they overlap in time, the shorter
        one's frames there are dropped."""
        a, b = self, other
        if len(b.frames) and len(a.frames) and b.frames[0] <= a.frames[-1]:
            if len(a) >= len(b):
                b = b._select(b.frames > a.frames[-1])
            else:
                a = a._select(a.frames < b.frames[0])
        return OfflineTrack(np.concatenate([a.frames, b.frames]), np.concatenate([a.boxes, b.boxes]),
                            np.concatenate([a.scores, b.scores]), np.concatenate([a.labels, b.labels]),
                            np.concatenate([a.desc, b.desc]), self.pieces + other.pieces,
                            edge=np.concatenate([a.edge, b.edge]))

    def _select(self, keep) -> OfflineTrack:
        return OfflineTrack(self.frames[keep], self.boxes[keep], self.scores[keep], self.labels[keep],
                            self.desc[keep], self.pieces, edge=self.edge[keep])


@dataclass
class OfflineTrajectory(Trajectory):
    """A :class:`~tdatrack.mining.trajectories.Trajectory` with each frame's provenance
    (``source``: indices into :data:`SOURCES`) and its track's confidence."""

    source: np.ndarray | None = None
    confidence: float = 0.0

    def trusted(self) -> np.ndarray:
        return trusted(self.source)


def trusted(source: np.ndarray) -> np.ndarray:
    """The trust rule of the training index: a frame's box is trusted when it is a detection or
    was tracked across a gap with the forward and backward passes agreeing."""
    source = np.asarray(source)
    return (source == DETECTED) | (source == TRACKED)


def source_counts(trajs) -> dict[str, int]:
    """Frames of each provenance over trajectories (those without one count as detected or
    interpolated by their ``observed``)."""
    n = np.zeros(len(SOURCES), np.int64)
    for t in trajs:
        s = getattr(t, "source", None)
        if s is None:
            s = np.where(np.asarray(t.observed, bool), DETECTED, INTERPOLATED)
        n += np.bincount(np.asarray(s, np.int64), minlength=len(SOURCES))[:len(SOURCES)]
    return {k: int(v) for k, v in zip(SOURCES, n)}


def provenance_strings(trajs) -> dict[str, dict]:
    """Per trajectory ("%02d"), its first frame and one letter a frame from there to its last
    (:data:`SOURCE_LETTERS`: detected, tracked, interpolated, extrapolated; "-": not in it)."""
    out = {}
    for t in trajs:
        f = np.asarray(t.frames, np.int64)
        if not len(f):
            continue
        s = np.full(int(f[-1] - f[0] + 1), "-")
        s[f - f[0]] = np.array(list(SOURCE_LETTERS))[np.asarray(t.source, np.int64)]
        out[f"{t.track_id:02d}"] = {"first": int(f[0]), "sources": "".join(s.tolist())}
    return out


# ----------------------------------------------------------------------------- (1) tracklets


class OfflineAssociator:
    """Feed ``update(detections, image)`` once per frame (the image gives the appearance; without
    it, motion alone links), then ``finish()`` for the kept tracks or ``trajectories(size)``."""

    def __init__(self, config: OfflineConfig | None = None):
        self.cfg = config or OfflineConfig()
        self.frame = -1
        self.next_id = 0
        # live tracklets (structure of arrays)
        self.ids = np.zeros(0, np.int64)
        self.pos = np.zeros((0, 2))
        self.vel = np.zeros((0, 2))
        self.lsize = np.zeros((0, 2))  # log w, log h
        self.last = np.zeros(0, np.int64)
        self.hits = np.zeros(0, np.int64)
        self.edge_last = np.zeros(0, bool)  # the last detection touched the image border
        # every kept detection, a frame's batch at a time: (frame, tracklet ids, xywh in stabilised
        # coordinates, scores, labels, desc, cut off by the image border)
        self._log: list[tuple] = []
        self.num_frames = 0
        self._spread = np.zeros(512)  # the last matched offsets of grown tracklets (a ring)
        self._n_spread = 0
        self.gate_scale = 1.0  # the adapted gates over the configured ones
        self.camera = (CameraShift(self.cfg.camera_side, self.cfg.camera_min_response, self.cfg.camera_rel_response,
                                   hold=self.cfg.camera_hold)
                       if self.cfg.camera else None)

    def update(self, dets: Detections, image: np.ndarray | None = None) -> None:
        c = self.cfg
        self.frame += 1
        t = self.frame
        self.num_frames = t + 1
        keep = dets.scores >= c.min_score
        xywh = xyxy_to_xywh(dets.boxes[keep].astype(np.float64))
        ok = (xywh[:, 2] > 0) & (xywh[:, 3] > 0)
        xywh = xywh[ok]
        edge = np.zeros(len(xywh), bool)
        if image is not None and c.edge_px >= 0:  # cut off by the frame (in image coordinates)
            H, W = image.shape[:2]
            edge = ((xywh[:, 0] <= c.edge_px) | (xywh[:, 1] <= c.edge_px)
                    | (xywh[:, 0] + xywh[:, 2] >= W - c.edge_px) | (xywh[:, 1] + xywh[:, 3] >= H - c.edge_px))
        if image is not None:  # the frame shrunk once (to about 320 px) serves the appearance and the camera
            reduced = reduce(image, 2 * c.camera_side)
            desc = describe_boxes(None, xywh, integral(reduced[0]), reduced[1])
        else:
            reduced, desc = None, describe_boxes(None, xywh)
        if self.camera is not None:
            xywh[:, :2] -= self.camera.update(None, reduced)
        scores = dets.scores[keep][ok].astype(np.float64)
        labels = dets.labels[keep][ok].astype(np.int64)
        # tracklets that skipped too many frames are closed
        alive = (t - self.last) <= c.tracklet_gap + 1
        if not alive.all():
            self._keep(alive)
        n_det = len(xywh)
        assigned = np.full(n_det, -1, np.int64)
        if n_det:
            center = xywh[:, :2] + xywh[:, 2:] / 2
            lsz = np.log(xywh[:, 2:])
            if len(self.ids):
                dt = (t - self.last).astype(np.float64)
                pred = self.pos + self.vel * dt[:, None]
                # the offset in units of the box's own width and height: a car in the next lane
                # (one height away) is as far as one a length ahead
                wh = np.maximum(0.5 * (np.exp(self.lsize)[:, None] + xywh[None, :, 2:]), c.min_unit)
                dist = np.linalg.norm((pred[:, None] - center[None]) / wh, axis=-1)
                ratio = np.abs(self.lsize.mean(1)[:, None] - lsz.mean(1)[None])
                gate = (np.where(self.hits > 1, c.gate, c.first_gate) + c.gate_growth * (dt - 1)) * self.gate_scale
                # a box cut off by the frame is not the object's size: no size gate on it
                cut = self.edge_last[:, None] | edge[None, :]
                valid = (dist <= gate[:, None]) & ((ratio <= np.log(c.max_size_ratio)) | cut)
                cost = np.where(valid, dist / gate[:, None] + 0.5 * ratio + c.score_weight * (1 - scores[None]), _BIG)
                rows_all, dets_all = [], []
                mature = self.hits >= c.min_hits
                free = np.ones(n_det, bool)
                for group in (np.flatnonzero(mature), np.flatnonzero(~mature)):
                    fd = np.flatnonzero(free)
                    if not len(group) or not len(fd):
                        continue
                    sub = cost[np.ix_(group, fd)]
                    if not (sub < _BIG).any():
                        continue
                    r, k = linear_sum_assignment(sub)
                    good = sub[r, k] < _BIG
                    r, k = group[r[good]], fd[k[good]]
                    rows_all.append(r)
                    dets_all.append(k)
                    free[k] = False
                if rows_all:
                    r = np.concatenate(rows_all)
                    k = np.concatenate(dets_all)
                    grown = (self.hits[r] >= c.min_hits) & (dt[r] == 1)
                    self._note_spread(dist[r[grown], k[grown]])
                    self._correct(r, center[k], lsz[k], pred[r], dt[r], t)
                    self.edge_last[r] = edge[k]
                    assigned[k] = self.ids[r]
            born = np.flatnonzero(assigned < 0)
            if len(born):
                nid = np.arange(self.next_id, self.next_id + len(born))
                self.next_id += len(born)
                assigned[born] = nid
                self.ids = np.concatenate([self.ids, nid])
                self.pos = np.concatenate([self.pos, center[born]])
                self.vel = np.concatenate([self.vel, np.zeros((len(born), 2))])
                self.lsize = np.concatenate([self.lsize, lsz[born]])
                self.last = np.concatenate([self.last, np.full(len(born), t)])
                self.hits = np.concatenate([self.hits, np.ones(len(born), np.int64)])
                self.edge_last = np.concatenate([self.edge_last, edge[born]])
            self._log.append((t, assigned, xywh, scores, labels, desc, edge))

    def _note_spread(self, d: np.ndarray) -> None:
        """Record matched offsets; from 30 of them on, the gates are scaled so that the
        configured gate is at least ``gate_spread`` x their median."""
        c = self.cfg
        if c.gate_spread <= 0 or not len(d):
            return
        n = len(self._spread)
        idx = (self._n_spread + np.arange(len(d))) % n
        self._spread[idx] = d
        before = self._n_spread
        self._n_spread += len(d)
        if self._n_spread >= 30 and (before < 30 or self._n_spread // 64 != before // 64):  # now and then
            med = float(np.median(self._spread[:min(self._n_spread, n)]))
            self.gate_scale = max(1.0, c.gate_spread * med / c.gate)

    def _correct(self, r, z, lz, pred, dt, t) -> None:
        c = self.cfg
        first = self.hits[r] == 1  # the second detection sets the velocity
        res = z - pred
        vel = self.vel[r] + c.beta * res / dt[:, None]
        vel[first] = ((z - self.pos[r]) / dt[:, None])[first]
        pos = pred + c.alpha * res
        pos[first] = z[first]
        self.pos[r] = pos
        self.vel[r] = vel
        self.lsize[r] += c.size_gain * (lz - self.lsize[r])
        self.last[r] = t
        self.hits[r] += 1

    def _keep(self, keep: np.ndarray) -> None:
        for name in ("ids", "pos", "vel", "lsize", "last", "hits", "edge_last"):
            setattr(self, name, getattr(self, name)[keep])

    # ---------------------------------------------------------------- whole video

    def tracklets(self) -> list[OfflineTrack]:
        """Every tracklet with at least ``min_hits`` detections, in order of first frame."""
        if not self._log:
            return []
        ids = np.concatenate([e[1] for e in self._log])
        frames = np.concatenate([np.full(len(e[1]), e[0]) for e in self._log])
        boxes = np.concatenate([e[2] for e in self._log])
        scores = np.concatenate([e[3] for e in self._log])
        labels = np.concatenate([e[4] for e in self._log])
        desc = np.concatenate([e[5] for e in self._log])
        edge = np.concatenate([e[6] for e in self._log])
        order = np.argsort(ids, kind="stable")  # the log is in frame order: stable keeps it per id
        ids, frames, boxes, scores, labels, desc, edge = (a[order] for a in (ids, frames, boxes, scores, labels,
                                                                              desc, edge))
        cuts = np.flatnonzero(np.diff(ids)) + 1
        out = []
        for a, b in zip([0, *cuts.tolist()], [*cuts.tolist(), len(ids)]):
            if b - a >= self.cfg.min_hits:
                out.append(OfflineTrack(frames[a:b], boxes[a:b], scores[a:b], labels[a:b], desc[a:b],
                                        edge=edge[a:b]))
        out.sort(key=lambda tr: int(tr.frames[0]))
        return out

    def finish(self) -> list[OfflineTrack]:
        """The kept tracks: tracklets linked (:func:`link`), scored (:func:`confidence`) and
        filtered by the keep rule, longest first."""
        c = self.cfg
        todo = link(resolve_crossings(self.tracklets(), c), c)
        kept = []
        while todo:
            tr = todo.pop()
            if len(tr) < c.min_detections:
                continue
            span = int(tr.frames[-1] - tr.frames[0] + 1)
            if len(tr) < c.min_density * span:
                # too sparse as a whole (a link to a stray piece): split at its longest gap, and
                # each part is judged on its own
                k = int(np.argmax(np.diff(tr.frames))) + 1
                todo += [tr._select(np.arange(len(tr)) < k), tr._select(np.arange(len(tr)) >= k)]
                continue
            tr.confidence, tr.features = confidence(tr)
            if tr.confidence >= c.min_confidence:
                kept.append(tr)
        kept.sort(key=lambda tr: (-len(tr), int(tr.frames[0])))
        return drop_duplicates(kept, c.duplicate_iou, c.duplicate_frac)

    def trajectories(self, image_size: tuple[int, int], num_frames: int | None = None) -> list[OfflineTrajectory]:
        """The kept tracks as trajectories (ids 1.. in order of first frame)."""
        n = self.num_frames if num_frames is None else num_frames
        cams = self.camera.matrices(max(n, self.num_frames)) if self.camera is not None else None
        out = []
        for tr in self.finish():
            traj = build_trajectory(tr, self.cfg, image_size, n, cams)
            if traj is not None:
                out.append(traj)
        out.sort(key=lambda t: (int(t.frames[0]), -len(t)))
        for i, t in enumerate(out, 1):
            t.track_id = i
        return out


# ----------------------------------------------------------------------------- (2) linking


def _line(f: np.ndarray, c: np.ndarray, at: float) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares line through (f, c): its value at ``at`` and its slope (0 with < 3 points)."""
    if len(f) < 3 or f[-1] == f[0]:
        return c.mean(0), np.zeros(c.shape[1])
    A = np.stack([f - at, np.ones(len(f))], 1).astype(np.float64)
    coef, *_ = np.linalg.lstsq(A, c, rcond=None)
    return coef[1], coef[0]


class _Ends(NamedTuple):
    """What a link sees of a tracklet's two ends."""

    end: np.ndarray  # the end's center on its fitted line
    v_end: np.ndarray  # and its velocity
    s_end: float  # the end's size (sqrt area)
    a_end: np.ndarray  # its appearance
    start: np.ndarray  # the same at the start
    v_start: np.ndarray
    s_start: float
    a_start: np.ndarray
    s_all: float  # the whole tracklet's median size
    cut_end: bool  # a box of the end touches the image border
    cut_start: bool


def _ends(tr: OfflineTrack, k: int, junction: int = 0) -> _Ends:
    """The lines are fitted to ``k`` detections, the end sizes are medians over ``junction`` of
    them (0: ``k``)."""
    k = min(len(tr), k)
    j = min(len(tr), junction if junction > 0 else k)
    c = tr.boxes[:, :2] + tr.boxes[:, 2:] / 2
    s = np.sqrt(tr.boxes[:, 2] * tr.boxes[:, 3])
    f = tr.frames.astype(np.float64)
    e, ve = _line(f[-k:], c[-k:], f[-1])
    b, vb = _line(f[:k], c[:k], f[0])
    return _Ends(e, ve, float(np.median(s[-j:])), _mean_descriptor(tr.desc[-min(k, 5):]),
                 b, vb, float(np.median(s[:j])), _mean_descriptor(tr.desc[:min(k, 5)]), float(np.median(s)),
                 bool(tr.edge[-j:].any()), bool(tr.edge[:j].any()))


def link_costs(tracks: list[OfflineTrack], cfg: OfflineConfig) -> np.ndarray:
    """(n, n) cost of continuing track i with track j (inf: not allowed)."""
    # each field of _Ends over the tracks: (n, ...) arrays
    end, vend, s_end, a_end, start, vstart, s_start, a_start, s_all, cut_end, cut_start = (
        np.asarray(v) for v in zip(*(_ends(t, cfg.link_fit, cfg.link_junction) for t in tracks)))
    first = np.array([t.frames[0] for t in tracks], np.float64)
    last = np.array([t.frames[-1] for t in tracks], np.float64)
    lab = np.array([t.label for t in tracks])
    gap = first[None, :] - last[:, None]  # (i, j)
    ok = (gap >= 1 - cfg.link_overlap) & (gap <= cfg.link_gap) & (first[None, :] > first[:, None])
    ok &= last[None, :] > last[:, None]
    ok &= (lab[:, None] == lab[None, :]) | (lab[:, None] < 0) | (lab[None, :] < 0)
    if cfg.link_unit == "whole":  # the unit: each side's larger of its end size and its median
        size = 0.5 * (np.maximum(s_end, s_all)[:, None] + np.maximum(s_start, s_all)[None, :])
    else:
        size = 0.5 * (s_end[:, None] + s_start[None, :])
    log_ratio = np.abs(np.log(s_end[:, None] / s_start[None, :]))
    # an end cut off by the image border has no size to compare
    log_ratio = np.where(cut_end[:, None] | cut_start[None, :], 0.0, log_ratio)
    ok &= log_ratio <= np.log(cfg.link_size_ratio)
    fwd = end[:, None] + vend[:, None] * gap[..., None]  # i's line carried to j's start
    bwd = start[None, :] - vstart[None, :] * gap[..., None]  # j's line carried back to i's end
    e_f = np.linalg.norm(fwd - start[None], axis=-1)
    e_b = np.linalg.norm(bwd - end[:, None], axis=-1)
    # the motion error: the mean of the two extrapolations' misses (the better of the two lets a
    # wrong pair through on one lucky side: link_error="min")
    err = (0.5 * (e_f + e_b) if cfg.link_error == "mean" else np.minimum(e_f, e_b)) / size
    # the motion error is Gaussian with a spread growing with the gap (the gate is 3 spreads):
    # its negative log-likelihood, so a long gap pays for its wider gate
    gate = cfg.link_distance + cfg.link_growth * np.maximum(gap, 1)
    app = appearance_distance(a_end, a_start)
    ok &= (err <= gate) & (app <= cfg.max_appearance)
    cost = 4.5 * (err / gate) ** 2 + 2 * np.log(gate / (cfg.link_distance + cfg.link_growth)) \
        + cfg.appearance_weight * app + cfg.size_weight * log_ratio
    if cfg.link_evidence > 0:
        n = np.array([len(t) for t in tracks], np.float64)
        weak = -np.log1p(-np.exp(-n / EVIDENCE_DETECTIONS))  # -log of the confidence's detection term
        cost = cost + cfg.link_evidence * (weak[:, None] + weak[None, :])
    return np.where(ok, cost, np.inf)


def contacts(tracks: list[OfflineTrack], iou: float, after: int = -1) -> list[tuple[int, int, int, int]]:
    """(first frame, last frame, i, j) of every contact after frame ``after``: a run of common
    frames where tracks i < j have boxes overlapping at IoU ≥ ``iou`` (runs less than 5
    frames apart are one), in order of first frame."""
    if len(tracks) < 2:
        return []
    idx = np.concatenate([np.full(len(t), k) for k, t in enumerate(tracks)])
    fr = np.concatenate([t.frames for t in tracks]).astype(np.int64)
    bx = np.concatenate([t.boxes for t in tracks])
    keep = fr > after
    idx, fr, bx = idx[keep], fr[keep], bx[keep]
    order = np.argsort(fr, kind="stable")
    idx, fr, bx = idx[order], fr[order], bx[order]
    cuts = np.flatnonzero(np.diff(fr)) + 1
    hits: dict[tuple[int, int], list[int]] = {}
    for a, b in zip([0, *cuts.tolist()], [*cuts.tolist(), len(fr)]):
        if b - a < 2:
            continue
        ov = iou_xywh(bx[a:b], bx[a:b])
        r, k = np.nonzero(np.triu(ov >= iou, 1))
        for u, v in zip(idx[a:b][r].tolist(), idx[a:b][k].tolist()):
            hits.setdefault((min(u, v), max(u, v)), []).append(int(fr[a]))
    out = []
    for (i, j), fs in hits.items():
        fs = np.asarray(fs)
        for run in np.split(fs, np.flatnonzero(np.diff(fs) >= 5) + 1):
            out.append((int(run[0]), int(run[-1]), i, j))
    out.sort()
    return out


def resolve_crossings(tracks: list[OfflineTrack], cfg: OfflineConfig) -> list[OfflineTrack]:
    """Tracklets whose boxes meet (:func:`contacts`) may have swapped objects there: the nearest
    detection decides each frame, and two objects side by side are equally near. For each
    contact (in time order), the two tracklets' parts before and after it are paired the way
    the link costs (:func:`link_costs`: each side's line fit carried across the contact,
    size, appearance) prefer — kept, or swapped after the contact. A side with fewer than
    ``crossing_min`` detections has no say (the pair is left as it is)."""
    if cfg.crossing_min <= 0 or len(tracks) < 2:
        return tracks
    tracks = list(tracks)
    after, big = -1, 50.0
    for _ in range(4 * len(tracks)):  # each contact once; the bound only guards the loop
        found = contacts(tracks, cfg.crossing_iou, after)
        swapped = False
        for s, e, i, j in found:
            after = max(after, s)
            P, Q = tracks[i], tracks[j]
            parts = []
            for tr in (P, Q):
                parts += [tr._select(tr.frames < s), tr._select((tr.frames >= s) & (tr.frames <= e)),
                          tr._select(tr.frames > e)]
            P1, P2, P3, Q1, Q2, Q3 = parts
            if min(len(P1), len(P3), len(Q1), len(Q3)) < cfg.crossing_min:
                continue
            C = link_costs([P1, Q1, P3, Q3], cfg)
            C = np.where(np.isfinite(C), C, big)
            keep, swap = C[0, 2] + C[1, 3], C[0, 3] + C[1, 2]
            if swap < keep:
                tracks[i] = P1.concat(P2).concat(Q3)
                tracks[j] = Q1.concat(Q2).concat(P3)
                tracks[i].pieces, tracks[j].pieces = P.pieces, Q.pieces
                after = e  # the contact is decided: look at later ones on the new tracks
                swapped = True
                break
        if not swapped:
            break
    return sorted(tracks, key=lambda tr: int(tr.frames[0]))


def link_limit(cfg: OfflineConfig) -> float:
    """The cost above which no pair is linked: that of the worst gated pair."""
    wide = (cfg.link_distance + cfg.link_growth * max(cfg.link_gap, 1)) / (cfg.link_distance + cfg.link_growth)
    return 4.5 + 2 * float(np.log(wide)) + cfg.appearance_weight + cfg.size_weight * np.log(cfg.link_size_ratio) + 0.01


def link(tracks: list[OfflineTrack], cfg: OfflineConfig) -> list[OfflineTrack]:
    """Join tracklets end to start (one-to-one, min total cost), ``link_rounds`` times (each round
    links the chains the previous one made; their longer fits judge the next links)."""
    tracks = list(tracks)
    for _ in range(cfg.link_rounds):
        if len(tracks) < 2 or cfg.link_gap <= 0:
            break
        cost = link_costs(tracks, cfg)
        if not np.isfinite(cost).any():
            break
        matches, _, _ = linear_assignment(np.where(np.isfinite(cost), cost, _BIG), link_limit(cfg))
        if not len(matches):
            break
        nxt = {int(i): int(j) for i, j in matches}
        targets = set(nxt.values())
        merged, absorbed = [], set()
        for h in range(len(tracks)):
            if h in targets:
                continue
            chain = tracks[h]
            j = nxt.get(h)
            while j is not None:
                chain = chain.concat(tracks[j])
                absorbed.add(j)
                j = nxt.get(j)
            merged.append(chain)
        tracks = sorted(merged, key=lambda tr: int(tr.frames[0]))
    return tracks


def drop_duplicates(tracks: list[OfflineTrack], iou: float, frac: float) -> list[OfflineTrack]:
    """``tracks`` (longest first) without those that double a longer one: detections on the same
    frames overlapping at IoU ≥ ``iou`` in at least ``frac`` of the track's detections."""
    if frac > 1:
        return tracks
    out: list[OfflineTrack] = []
    for tr in tracks:
        dup = False
        for big in out:
            common, ia, ib = np.intersect1d(tr.frames, big.frames, assume_unique=True, return_indices=True)
            if len(common) < frac * len(tr):
                continue
            if (iou_rows(tr.boxes[ia], big.boxes[ib]) >= iou).sum() >= frac * len(tr):
                dup = True
                break
        if not dup:
            out.append(tr)
    return out


# ----------------------------------------------------------------------------- (3) confidence


def confidence(tr: OfflineTrack) -> tuple[float, dict]:
    """The whole track's confidence in [0, 1] and what it is made of: the number of detections,
    their mean score, the motion's smoothness (median distance of a detection's center from
    the Gaussian-smoothed path, in sizes) and the appearance's consistency (mean NCC of the
    detections' patches with their mean)."""
    n = len(tr)
    f = tr.frames.astype(np.float64)
    c = tr.boxes[:, :2] + tr.boxes[:, 2:] / 2
    s = np.sqrt(tr.boxes[:, 2] * tr.boxes[:, 3])
    if n >= 3:
        full = np.arange(f[0], f[-1] + 1)
        path = np.stack([np.interp(full, f, c[:, k]) for k in range(2)], 1)
        path = gaussian_filter1d(path, 2.0, axis=0, mode="nearest")
        resid = float(np.median(np.linalg.norm(path[(f - f[0]).astype(int)] - c, axis=1) / s))
    else:
        resid = 1.0
    P = PATCH * PATCH
    have = np.abs(tr.desc[:, :P]).sum(1) > 0
    if have.sum() >= 2:
        m = _mean_descriptor(tr.desc[have])
        consistency = float(np.clip(tr.desc[have, :P] @ m[:P], 0, 1).mean())
    else:
        consistency = 0.5  # unknown
    mean_score = float(tr.scores.mean())
    conf = (1 - np.exp(-n / EVIDENCE_DETECTIONS)) * np.sqrt(mean_score) * np.exp(-resid / 0.3) * (0.5 + 0.5 * consistency)
    return float(conf), {"detections": n, "mean_score": round(mean_score, 4), "motion_residual": round(resid, 4),
                         "appearance_consistency": round(consistency, 4), "pieces": tr.pieces}


# ----------------------------------------------------------------------------- (4) trajectories


def build_trajectory(tr: OfflineTrack, cfg: OfflineConfig, image_size: tuple[int, int],
                     num_frames: int, cams: np.ndarray | None = None) -> OfflineTrajectory | None:
    """One kept track → a trajectory over every frame from its first to its last detection (gaps
    over ``max_gap`` left out) and up to ``extrapolate`` frames beyond; None when fewer than
    ``min_length`` frames survive the filters. ``cams``: (frames, 3, 3) stabilised → image
    transforms (translations) when the track's boxes are in stabilised coordinates."""
    W, H = image_size
    f = tr.frames.astype(np.int64)
    b = tr.boxes
    st = np.concatenate([b[:, :2] + b[:, 2:] / 2, np.log(b[:, 2:]), tr.scores[:, None]], 1)
    if cfg.median > 1 and len(f) >= cfg.median:
        st[:, :4] = median_filter(st[:, :4], size=(cfg.median, 1), mode="nearest")
    full = np.arange(f[0], f[-1] + 1)
    nxt = np.searchsorted(f, full)
    gap = f[np.minimum(nxt, len(f) - 1)] - f[np.maximum(nxt - 1, 0)] - 1
    det = np.isin(full, f)
    full = full[det | (gap <= cfg.max_gap)]
    det = np.isin(full, f)
    st = np.stack([np.interp(full, f, st[:, k]) for k in range(st.shape[1])], 1)
    inner = (full[0], full[-1])
    full, st, det = extrapolate_ends(full, st, det, cfg.extrapolate, image_size, num_frames, cams=cams)
    source = np.where(det, DETECTED, INTERPOLATED)
    source[(full < inner[0]) | (full > inner[1])] = EXTRAPOLATED
    runs = np.split(np.arange(len(full)), np.flatnonzero(np.diff(full) > 1) + 1)
    for r in runs:
        st[r, :4] = gauss_smooth(st[r, :4], cfg.smooth_sigma)
    if cams is not None:
        st[:, :2] += cams[full, :2, 2]
    w, h = np.exp(st[:, 2]), np.exp(st[:, 3])
    x1, y1 = np.clip(st[:, 0] - w / 2, 0, W), np.clip(st[:, 1] - h / 2, 0, H)
    x2, y2 = np.clip(st[:, 0] + w / 2, 0, W), np.clip(st[:, 1] + h / 2, 0, H)
    bw, bh = x2 - x1, y2 - y1
    with np.errstate(divide="ignore", invalid="ignore"):
        aspect = bw / bh
    good = (bw > 0) & (bh > 0) & (bw * bh >= cfg.min_area) & (bw * bh <= cfg.max_area_frac * W * H) \
        & (aspect >= cfg.aspect[0]) & (aspect <= cfg.aspect[1])
    core = good & (source != EXTRAPOLATED)
    if core.sum() < max(cfg.min_length, 1) or not (det & good).any():
        return None
    return OfflineTrajectory(0, full[good], np.stack([x1, y1, bw, bh], 1)[good], st[good, 4], det[good], tr.label,
                             source=source[good], confidence=tr.confidence)


def associate_offline(detections: list[Detections], images=None, config: OfflineConfig | None = None,
                      image_size: tuple[int, int] | None = None) -> list[OfflineTrajectory]:
    """Convenience: the offline association of a list of per-frame detections (and frames)."""
    a = OfflineAssociator(config)
    for i, d in enumerate(detections):
        a.update(d, None if images is None else images[i])
    if image_size is None:
        if images is None:
            raise TdaError("associate_offline needs image_size without images")
        image_size = (images[0].shape[1], images[0].shape[0])
    return a.trajectories(image_size, len(detections))


__all__ = ["DETECTED", "EXTRAPOLATED", "INTERPOLATED", "SOURCES", "SOURCE_LETTERS", "TRACKED",
           "CameraShift", "OfflineAssociator", "OfflineConfig", "OfflineTrack", "OfflineTrajectory",
           "appearance_distance", "associate_offline", "block_means", "build_trajectory", "confidence", "contacts",
           "describe_boxes", "drop_duplicates", "integral", "link", "link_costs", "link_limit",
           "provenance_strings", "reduce", "resolve_crossings", "source_counts", "trusted"]
