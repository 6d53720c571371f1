"""Association of per-frame detections into trajectories.

Ours (``AssociationConfig()``) against the official recipe (``AssociationConfig.official()``,
spec §6.2: ByteTrack with IoU on the last matched box, its Kalman filter propagated but never
read):

* two-stage ByteTrack matching: high-score detections against all tracks, then low-score ones
  against the tracks still unmatched, then tentative tracks; birth from leftover high
  detections, confirmation after ``min_hits`` matches, loss, removal after ``max_lost`` frames;
* a constant-velocity Kalman filter on (cx, cy, w, h) whose prediction is what the detections
  are matched against and whose posterior is the output box; measurement noise grows as the
  detection score falls (a low-score night box moves the state less);
* camera-motion compensation: a similarity transform fitted (RANSAC) to Lucas–Kanade flow of
  background points; its change from the previous frame moves every track before matching —
  a UAV's jerks move the whole image;
* the fine cue in the spirit of NetTrack's points: a grid of points inside each track, carried
  by pyramidal Lucas–Kanade from frame to frame (kept where they move with their track's
  median), and the fraction of them inside a detection (times an area-ratio term) mixed into
  the similarity. CoTracker is replaced by OpenCV's LK: no weights. Background and track
  points share one LK pass a frame, on a 160-px copy of the frame; only the background points
  get the backward pass (OpenCV's Python binding cannot take prebuilt pyramids, so each call
  rebuilds them).

All tracks live in arrays (structure of arrays): the Kalman steps, IoUs and point tests are a
few numpy calls per frame whatever the number of tracks.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .detectors import Detections

TENTATIVE, TRACKED, LOST = 0, 1, 2


@dataclass
class AssociationConfig:
    high_thresh: float = 0.45  # first-stage detections
    low_thresh: float = 0.1  # second-stage floor (below: ignored)
    new_track_thresh: float = 0.55  # a leftover high detection starts a track
    match_thresh: float = 0.8  # max cost (1 - similarity) in stage 1
    low_match_thresh: float = 0.5  # stage 2 (low-score detections, tracked tracks only)
    unconfirmed_match_thresh: float = 0.7  # stage 3 (tentative tracks)
    tentative_low: bool = True  # stage 3 also offers the leftover low-score detections
    tentative_max_miss: int = 2  # frames a tentative track may go unmatched (ByteTrack: 0)
    min_hits: int = 2  # matches before a track is confirmed (born on frame 1: at once)
    max_lost: int = 30  # frames a lost track is kept for re-identification
    fuse_score: bool = True  # stage-1 similarity x detection score (ByteTrack)
    duplicate_iou: float = 0.85  # tracked/lost duplicates: the younger is removed
    use_kalman: bool = True  # match against the KF prediction and output the KF posterior
    use_points: bool = True  # the LK point cue
    camera_motion: bool = True  # LK background flow → similarity transform of all tracks
    point_weight: float = 0.5  # similarity = (1-w) IoU + w points, for tracks with points
    grid: int = 3  # points per side inside each track (NetTrack: 3x3)
    # LK on frames downscaled to 160 px, 9x9 windows, 2 pyramid levels: on the mining benchmark
    # (40 scenes) as good as 640 px / 15x15 / 3 levels with both checks, at a tenth of the cost
    flow_side: int = 160  # LK runs on frames downscaled to this longest side
    lk_window: int = 9  # LK window side (pixels of the downscaled frame)
    lk_levels: int = 2  # pyramid levels above the base
    lk_iters: int = 10  # iterations per level
    lk_min_eig: float = 1e-4  # LK's minimum-eigenvalue test (flat, textureless windows fail it)
    flow_resize: str = "area"  # downscaling of the colour frame for LK: area (averages) or linear (samples)
    camera_refine: str = "ls"  # RANSAC's model refit by least squares on its inliers, or "lm": OpenCV's Levenberg–Marquardt (10x slower, the same tracks)
    fb_check: bool = False  # forward-backward check of the tracks' points (else: a track consensus)
    camera_fb_check: bool = True  # the same for the background points (else: RANSAC alone)
    camera_grid: tuple[int, int] = (8, 6)  # background points across x, y (full-lk: 12 x 8, no better)
    std_pos: float = 1 / 20  # KF noise weights (ByteTrack's)
    std_vel: float = 1 / 160

    def __post_init__(self):
        from ..errors import TdaError

        if self.flow_resize not in ("area", "linear"):
            raise TdaError(f"flow_resize must be area or linear, got {self.flow_resize!r}")
        if self.camera_refine not in ("ls", "lm"):
            raise TdaError(f"camera_refine must be ls or lm, got {self.camera_refine!r}")

    @classmethod
    def official(cls) -> "AssociationConfig":
        """The official recipe (spec §6.2, coarse tracker): IoU-only ByteTrack, track_thresh 0.4,
        low detections above 0.01, match limits 0.95/0.7/0.7, births from 0.4, Kalman unused."""
        return cls(high_thresh=0.4, low_thresh=0.01, new_track_thresh=0.4, match_thresh=0.95,
                   low_match_thresh=0.7, unconfirmed_match_thresh=0.7, tentative_low=False,
                   tentative_max_miss=0, min_hits=2, max_lost=30,
                   duplicate_iou=0.85, use_kalman=False, use_points=False, camera_motion=False)

    @classmethod
    def full_lk(cls) -> "AssociationConfig":
        """The LK pass at 640 px, 15x15 windows, 3 levels, 20 iterations, every point checked
        forward-backward, OpenCV's LM camera refinement: the former default, which the
        shipped models were mined with (4-5x slower, no better on the mining benchmark)."""
        return cls(flow_side=640, lk_window=15, lk_levels=3, lk_iters=20, fb_check=True, camera_refine="lm",
                   camera_grid=(12, 8))

    @classmethod
    def preset(cls, name: str) -> "AssociationConfig":
        if name in ("tdatrack", "ours", "default"):
            return cls()
        if name == "fast":  # no LK points / camera motion: ~10x faster, weaker under camera jerks
            return cls(use_points=False, camera_motion=False)
        if name == "official":
            return cls.official()
        if name == "full-lk":
            return cls.full_lk()
        from ..errors import TdaError

        raise TdaError(f"--association must be tdatrack, full-lk, fast or official, got {name!r}")


@dataclass
class RawTrack:
    """What the associator hands to post-processing: matched frames only (0-based)."""

    track_id: int
    frames: list[int] = field(default_factory=list)
    boxes: list[np.ndarray] = field(default_factory=list)  # x, y, w, h
    scores: list[float] = field(default_factory=list)
    label_votes: dict[int, float] = field(default_factory=dict)

    @property
    def label(self) -> int:
        return max(self.label_votes, key=self.label_votes.get) if self.label_votes else -1


# ----------------------------------------------------------------------------- helpers


def linear_assignment(cost: np.ndarray, thresh: float):
    """Min-cost matching with a cost limit: (matches (K, 2), unmatched rows, unmatched cols)."""
    n, m = cost.shape
    if n == 0 or m == 0:
        return np.empty((0, 2), int), np.arange(n), np.arange(m)
    try:
        import lap

        _, x, _ = lap.lapjv(np.ascontiguousarray(cost, np.float64), extend_cost=True, cost_limit=thresh)
        rows = np.flatnonzero(x >= 0)
        matches = np.stack([rows, x[rows]], 1)
    except ImportError:  # scipy (a core dependency) when lap is not installed
        from scipy.optimize import linear_sum_assignment

        r, c = linear_sum_assignment(np.where(cost > thresh, thresh + 1e3, cost))
        ok = cost[r, c] <= thresh
        matches = np.stack([r[ok], c[ok]], 1)
    free_r = np.ones(n, bool)
    free_r[matches[:, 0]] = False
    free_c = np.ones(m, bool)
    free_c[matches[:, 1]] = False
    return matches, np.flatnonzero(free_r), np.flatnonzero(free_c)


def _iou_xywh(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ax2, ay2 = a[:, 0] + a[:, 2], a[:, 1] + a[:, 3]
    bx2, by2 = b[:, 0] + b[:, 2], b[:, 1] + b[:, 3]
    iw = np.minimum(ax2[:, None], bx2[None]) - np.maximum(a[:, None, 0], b[None, :, 0])
    ih = np.minimum(ay2[:, None], by2[None]) - np.maximum(a[:, None, 1], b[None, :, 1])
    inter = np.clip(iw, 0, None) * np.clip(ih, 0, None)
    union = (a[:, 2] * a[:, 3])[:, None] + (b[:, 2] * b[:, 3])[None] - inter
    return inter / np.maximum(union, 1e-9)


def _in_boxes(pts: np.ndarray, boxes_xywh: np.ndarray) -> np.ndarray:
    """(..., 2) points x (M, 4) boxes → (..., M): the point lies in the box (edges included)."""
    x, y = pts[..., 0, None], pts[..., 1, None]
    b = boxes_xywh
    return (x >= b[:, 0]) & (x <= b[:, 0] + b[:, 2]) & (y >= b[:, 1]) & (y <= b[:, 1] + b[:, 3])


def _to_xywh(xyxy: np.ndarray) -> np.ndarray:
    b = np.asarray(xyxy, np.float64).reshape(-1, 4).copy()
    b[:, 2:] -= b[:, :2]
    return b


class _Flow:
    """Pyramidal LK on a downscaled, brightness-normalised grey frame (night frames are dark:
    a gain keeps LK's eigenvalue test from rejecting every point)."""

    def __init__(self, side: int, window: int = 15, levels: int = 3, iters: int = 20, min_eig: float = 1e-4,
                 interp: str = "area"):
        import cv2

        self.cv2, self.side = cv2, side
        self.interp = {"area": cv2.INTER_AREA, "linear": cv2.INTER_LINEAR}[interp]
        self.scale = 1.0
        self.lk = dict(winSize=(window, window), maxLevel=levels,
                       criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, iters, 0.03),
                       minEigThreshold=min_eig)

    def gray(self, image: np.ndarray) -> np.ndarray:
        cv2 = self.cv2
        h, w = image.shape[:2]
        self.scale = min(1.0, self.side / max(h, w))
        size = (max(1, round(w * self.scale)), max(1, round(h * self.scale)))
        # area: grey first (averaging one channel is cheaper); linear samples, so the colour
        # frame is shrunk first and 1/scale² fewer pixels are converted
        g = image
        if self.scale < 1 and self.interp == cv2.INTER_AREA:
            # exact halvings first: linear at scale 1/2 is the 2x2 average (area's own result,
            # up to rounding) and runs on the colour frame 2-3x faster than grey + area
            while g.shape[1] >= 2 * size[0] and g.shape[0] >= 2 * size[1] and g.shape[1] % 2 == 0 and g.shape[0] % 2 == 0:
                g = cv2.resize(g, (g.shape[1] // 2, g.shape[0] // 2), interpolation=cv2.INTER_LINEAR)
        elif self.scale < 1:
            g = cv2.resize(g, size, interpolation=cv2.INTER_LINEAR)
        g = cv2.cvtColor(g, cv2.COLOR_BGR2GRAY) if g.ndim == 3 else g
        if g.shape[::-1] != size:
            g = cv2.resize(g, size, interpolation=self.interp)
        m = cv2.mean(g)[0]  # numpy's uint8 mean is 10x slower
        if m < 60:
            g = cv2.convertScaleAbs(g, alpha=min(8.0, 90.0 / max(m, 1.0)))
        return g

    def track(self, prev: np.ndarray, cur: np.ndarray, pts: np.ndarray, check=True):
        """Points (K, 2) in full-resolution pixels → new points and a validity mask.

        ``check``: True, False, a (K,) mask or a slice of the points to verify by the
        forward–backward test (error ≤ 1 px); the others keep LK's own status (RANSAC or a
        consensus judges them)."""
        if len(pts) == 0:
            return pts, np.zeros(0, bool)
        cv2, s = self.cv2, self.scale
        p0 = (pts * s).astype(np.float32).reshape(-1, 1, 2)
        p1, st1, _ = cv2.calcOpticalFlowPyrLK(prev, cur, p0, None, **self.lk)
        h, w = cur.shape
        q = p1.reshape(-1, 2)
        ok = (st1.ravel() == 1) & (q[:, 0] >= 0) & (q[:, 1] >= 0) & (q[:, 0] < w) & (q[:, 1] < h)
        if isinstance(check, slice):
            sel = np.zeros_like(ok)
            sel[check] = ok[check]
        else:
            sel = np.broadcast_to(np.asarray(check, bool), ok.shape) & ok
        if sel.any():
            p0b, st2, _ = cv2.calcOpticalFlowPyrLK(cur, prev, p1[sel], None, **self.lk)
            ok[sel] = (st2.ravel() == 1) & (np.linalg.norm((p0b - p0[sel]).reshape(-1, 2), axis=1) < 1.0)
        return q / s, ok


def _similarity_lsq(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Least-squares similarity (rotation, uniform scale, translation) src → dst, as 2x3: the
    closed form of Umeyama without reflection — what LM converges to, in a few array ops."""
    ms, md = src.mean(0), dst.mean(0)
    a, b = src - ms, dst - md
    ax, ay, bx, by = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
    den = max(ax @ ax + ay @ ay, 1e-12)
    c = (ax @ bx + ay @ by) / den  # s cos θ
    d = (ax @ by - ay @ bx) / den  # s sin θ
    return np.array([[c, -d, md[0] - c * ms[0] + d * ms[1]], [d, c, md[1] - d * ms[0] - c * ms[1]]])


# ----------------------------------------------------------------------------- the associator


class Associator:
    """Feed ``update(detections, image)`` once per frame, then ``finish()``."""

    def __init__(self, config: AssociationConfig | None = None):
        self.cfg = c = config or AssociationConfig()
        self.frame = -1
        self.next_id = 1
        self.mean = np.zeros((0, 8))
        self.cov = np.zeros((0, 4, 3))  # per coordinate: (pp, pv, vv)
        self.last = np.zeros((0, 4))  # last matched detection box (what the official recipe reads)
        self.ids = np.zeros(0, int)
        self.state = np.zeros(0, int)
        self.hits = np.zeros(0, int)
        self.since = np.zeros(0, int)  # frames since the last match
        self.start = np.zeros(0, int)
        g = c.grid
        self.npts = g * g if c.use_points else 0
        self.pts = np.zeros((0, self.npts, 2))
        self.pvalid = np.zeros((0, self.npts), bool)
        u = (np.arange(g) + 0.5) / g * 0.7 + 0.15  # interior grid: 15 %..85 % of the box
        self._grid = np.stack(np.meshgrid(u, u), -1).reshape(-1, 2)
        self.flow = _Flow(c.flow_side, c.lk_window, c.lk_levels, c.lk_iters, c.lk_min_eig, c.flow_resize) if (c.use_points or c.camera_motion) else None
        self._prev_gray = None
        self._bg_grid = None  # ((downscaled shape, scale), the camera's background grid)
        self._last_M = None  # the previous frame's camera transform
        self._pred = None  # predicted boxes, cached while a frame is matched
        self.tracks: dict[int, RawTrack] = {}  # all tracks ever matched (tentative included)
        self.removed_tentative: set[int] = set()
        # cumulative camera transforms, frame 0 → frame t (3x3): post-processing links
        # tracklets in these stabilised coordinates
        self.camera: list[np.ndarray] = []
        # per frame, the detections no track took (xywh, scores, labels): post-processing
        # extends trajectory ends with them, offline
        self.leftovers: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    # ---------------------------------------------------------------- Kalman filter (batched)

    # F = [[I, I], [0, I]], H = [I, 0], and Q, R and the initial covariance are diagonal, so
    # the covariance never couples coordinates: it is kept as four 2x2 blocks (position,
    # velocity) per track, ``cov[:, i] = (pp, pv, vv)`` of coordinate i — the same filter as
    # the full 8x8 one, in a few array operations.

    def _q(self, box_wh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = self.cfg
        wh = np.concatenate([box_wh, box_wh], 1)  # (w, h, w, h) for (cx, cy, w, h)
        return (c.std_pos * wh) ** 2, (c.std_vel * wh) ** 2

    def _predict(self) -> None:
        if not len(self.mean):
            return
        m, P = self.mean, self.cov
        m[:, :4] += m[:, 4:]
        qp, qv = self._q(np.maximum(m[:, 2:4], 1.0))
        pp, pv, vv = P[..., 0], P[..., 1], P[..., 2]
        P[..., 0] = pp + 2 * pv + vv + qp
        P[..., 1] = pv + vv
        P[..., 2] = vv + qv
        # a lost track's size velocity is not trusted: it would shrink or blow up the box
        lost = self.since > 0
        m[lost, 6:] *= 0.5
        m[:, 2:4] = np.maximum(m[:, 2:4], 1.0)

    def _update(self, idx: np.ndarray, z_cxcywh: np.ndarray, score: np.ndarray) -> None:
        c = self.cfg
        m, P = self.mean[idx], self.cov[idx]
        wh = np.concatenate([z_cxcywh[:, 2:4], z_cxcywh[:, 2:4]], 1)
        r = (c.std_pos * wh) ** 2 * (1.5 - np.clip(score, 0, 1))[:, None]  # low score → noisier
        pp, pv, vv = P[..., 0], P[..., 1], P[..., 2]
        kp, kv = pp / (pp + r), pv / (pp + r)
        innov = z_cxcywh - m[:, :4]
        m[:, :4] += kp * innov
        m[:, 4:] += kv * innov
        P = np.stack([(1 - kp) * pp, (1 - kp) * pv, vv - kv * pv], -1)
        self.mean[idx], self.cov[idx] = m, P

    @staticmethod
    def _init_cov(z: np.ndarray, c: AssociationConfig) -> np.ndarray:
        wh = np.concatenate([z[:, 2:4], z[:, 2:4]], 1)
        return np.stack([(2 * c.std_pos * wh) ** 2, np.zeros_like(wh), (10 * c.std_vel * wh) ** 2], -1)

    # ---------------------------------------------------------------- geometry

    def _pred_xywh(self) -> np.ndarray:
        """What detections are matched against: the KF prediction, or the last box (official)."""
        if self._pred is not None:
            return self._pred
        if not self.cfg.use_kalman:
            return self.last.copy()
        m = self.mean
        return np.stack([m[:, 0] - m[:, 2] / 2, m[:, 1] - m[:, 3] / 2, m[:, 2], m[:, 3]], 1)

    def _background_points(self, shape, tracks_xywh) -> np.ndarray:
        """A grid over the frame (full-resolution pixels), minus the points inside a track."""
        key = (shape, self.flow.scale)
        if self._bg_grid is None or self._bg_grid[0] != key:
            h, w = shape
            nx, ny = self.cfg.camera_grid
            gx, gy = np.meshgrid(np.linspace(0.04, 0.96, nx) * w, np.linspace(0.06, 0.94, ny) * h)
            self._bg_grid = key, np.stack([gx.ravel(), gy.ravel()], 1) / self.flow.scale
        pts = self._bg_grid[1]
        if len(tracks_xywh):
            pts = pts[~_in_boxes(pts, tracks_xywh).any(1)]
        return pts

    def _fit_camera(self, pts, q, ok) -> np.ndarray | None:
        """Similarity transform prev → cur (RANSAC) from the background points' flow."""
        if ok.sum() < 8:
            return None
        s = self.flow.scale
        src, dst = pts[ok], q[ok]
        lm = self.cfg.camera_refine == "lm"
        M, inl = self.flow.cv2.estimateAffinePartial2D(src, dst, method=self.flow.cv2.RANSAC,
                                                       ransacReprojThreshold=2.0 / s, refineIters=10 if lm else 0)
        if M is None or inl is None or inl.sum() < max(8, 0.4 * ok.sum()):
            return None
        if lm:
            return M
        inl = inl.ravel().astype(bool)
        return _similarity_lsq(src[inl], dst[inl])

    def _consensus(self, old: np.ndarray, new: np.ndarray, valid: np.ndarray) -> np.ndarray:
        """Without the forward-backward check: a track's point is kept when its motion agrees
        with the median motion of the track's points (a rigid object moves as one)."""
        if not valid.any():
            return valid
        d = new - old  # (N, P, 2)
        k = valid.sum(1)  # valid points per track; the median over those (NaNs sort last)
        srt = np.sort(np.where(valid[..., None], d, np.nan), axis=1)
        lo = np.maximum((k - 1) // 2, 0)[:, None, None]
        hi = (k // 2)[:, None, None]
        med = 0.5 * (np.take_along_axis(srt, np.broadcast_to(lo, (len(k), 1, 2)), 1)
                     + np.take_along_axis(srt, np.broadcast_to(hi, (len(k), 1, 2)), 1))
        size = np.sqrt(np.maximum(self._pred[:, 2] * self._pred[:, 3], 1.0))[:, None]
        err = np.sqrt(((d - med) ** 2).sum(2))
        return valid & (err <= np.maximum(1.5, 0.1 * size))

    def _apply_camera(self, M: np.ndarray, M_prev: np.ndarray) -> None:
        """Move the tracks by the change of camera motion, M(p) - M_prev(p).

        The filter works in image coordinates, so its velocity already holds the camera's
        steady motion (and a new track's zero velocity means "still in the image", the right
        prior when the UAV follows its targets); only the change — a gust, a jerk, a turn —
        is unpredictable, and that is what moves positions and velocities here."""
        if not len(self.mean):
            return
        m = self.mean
        d = m[:, :2] @ (M[:, :2] - M_prev[:, :2]).T + (M[:, 2] - M_prev[:, 2])
        det, det_prev = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0], M_prev[0, 0] * M_prev[1, 1] - M_prev[0, 1] * M_prev[1, 0]
        ratio = float(np.sqrt(abs(det) / max(abs(det_prev), 1e-9)))
        m[:, :2] += d
        m[:, 4:6] += d
        m[:, 2:4] *= ratio
        c = self.last[:, :2] + self.last[:, 2:] / 2
        dl = c @ (M[:, :2] - M_prev[:, :2]).T + (M[:, 2] - M_prev[:, 2])
        self.last[:, :2] += dl - self.last[:, 2:] * (ratio - 1) / 2
        self.last[:, 2:] *= ratio

    def _point_sim(self, det_xywh: np.ndarray) -> np.ndarray | None:
        """(tracks, dets) fraction of each track's live points inside each detection x area term."""
        if not self.npts or not len(self.ids) or not len(det_xywh):
            return None
        b, v = det_xywh, self.pvalid
        inside = _in_boxes(self.pts, b) & v[..., None]  # (tracks, points, dets)
        n = v.sum(1)
        frac = inside.sum(1) / np.maximum(n, 1)[:, None]
        pred = self._pred  # the frame's prediction, computed once before matching
        a_t = np.maximum(pred[:, 2] * pred[:, 3], 1e-6)[:, None]
        a_d = np.maximum(b[:, 2] * b[:, 3], 1e-6)[None]
        area = np.sqrt(np.minimum(a_t, a_d) / np.maximum(a_t, a_d))
        sim = frac * area
        sim[n < 3] = np.nan  # too few points: IoU alone
        return sim

    def _similarity(self, det_xywh: np.ndarray) -> np.ndarray:
        """(tracks, dets) similarity of the frame: IoU with the prediction, mixed with the point
        cue where a track has enough live points. Computed once; each stage reads a block."""
        if not len(self.ids) or not len(det_xywh):
            return np.zeros((len(self.ids), len(det_xywh)))
        sim = _iou_xywh(self._pred, det_xywh)
        pt = self._point_sim(det_xywh)
        if pt is not None:
            w = self.cfg.point_weight
            sim = np.where(np.isnan(pt), sim, (1 - w) * sim + w * np.nan_to_num(pt))
        return sim

    def _cost(self, sim, rows, cols, det_scores, fuse) -> np.ndarray:
        block = sim[np.ix_(rows, cols)]
        if fuse and self.cfg.fuse_score:
            block = block * det_scores[cols][None]
        return 1.0 - block

    # ---------------------------------------------------------------- main step

    def update(self, dets: Detections, image: np.ndarray | None = None) -> None:
        c = self.cfg
        self.frame += 1
        t = self.frame
        det_xywh = _to_xywh(dets.boxes)
        scores = dets.scores.astype(np.float64)
        labels = dets.labels

        gray = self.flow.gray(image) if (self.flow is not None and image is not None) else None
        have_flow = gray is not None and self._prev_gray is not None and self._prev_gray.shape == gray.shape
        # 1. one LK pass (one pyramid build per frame pair) carries the background points of
        # the camera estimate and every track's points
        C = self.camera[-1] if self.camera else np.eye(3)
        flat = live = None
        if have_flow:
            bg = (self._background_points(gray.shape, self._pred_xywh()) if c.camera_motion
                  else np.zeros((0, 2)))
            if self.npts and len(self.ids):
                live = self.pvalid.reshape(-1)
                flat = self.pts.reshape(-1, 2)
            nb = len(bg)
            pts = bg if flat is None else np.concatenate([bg, flat[live]])
            if c.camera_fb_check == c.fb_check:
                check = c.fb_check
            elif c.camera_fb_check:
                check = slice(0, nb)
            else:
                check = slice(nb, None)
            q, ok = self.flow.track(self._prev_gray, gray, pts, check=check)
            if c.camera_motion:
                M = self._fit_camera(bg, q[:nb], ok[:nb])
                if M is None:  # no estimate: assume the camera keeps its motion
                    M = self._last_M
                if M is not None:
                    self._apply_camera(M, self._last_M if self._last_M is not None else M)
                    self._last_M = M
                    C = np.vstack([M, [0, 0, 1]]) @ C
        self.camera.append(C)
        # 2. the Kalman prediction, then each track's points at this frame
        self._predict()
        self.since += 1
        self._pred = self._pred_xywh()  # fixed until the updates below
        if flat is not None:
            new = flat.copy()
            new[live] = q[nb:]
            valid = np.zeros_like(live)
            valid[live] = ok[nb:]
            new, valid = new.reshape(self.pts.shape), valid.reshape(self.pvalid.shape)
            if not c.fb_check:
                valid = self._consensus(self.pts, new, valid)
            self.pts, self.pvalid = new, valid
        elif self.npts and not have_flow:
            self.pvalid[:] = False

        high = np.flatnonzero(scores >= c.high_thresh)
        low = np.flatnonzero((scores >= c.low_thresh) & (scores < c.high_thresh))
        confirmed = np.flatnonzero(self.state != TENTATIVE)
        tentative = np.flatnonzero(self.state == TENTATIVE)
        matched_rows, matched_dets = [], []

        sim = self._similarity(det_xywh)
        # stage 1: confirmed (tracked + lost) tracks x high detections
        m1, un_r, un_h = linear_assignment(self._cost(sim, confirmed, high, scores, True), c.match_thresh)
        matched_rows += [confirmed[m1[:, 0]]]
        matched_dets += [high[m1[:, 1]]]
        # stage 2: the still tracked ones x low detections (no score fusion: all are low)
        rest = confirmed[un_r]
        rest = rest[self.state[rest] == TRACKED]
        m2, _, un_l = linear_assignment(self._cost(sim, rest, low, scores, False), c.low_match_thresh)
        matched_rows += [rest[m2[:, 0]]]
        matched_dets += [low[m2[:, 1]]]
        # stage 3: tentative tracks x leftover high detections (then x leftover low ones)
        left = high[un_h]
        m3, un_t, un_left = linear_assignment(self._cost(sim, tentative, left, scores, True),
                                              c.unconfirmed_match_thresh)
        matched_rows += [tentative[m3[:, 0]]]
        matched_dets += [left[m3[:, 1]]]
        if c.tentative_low and len(un_t):
            t_rest, low_left = tentative[un_t], low[un_l]
            m4, _, _ = linear_assignment(self._cost(sim, t_rest, low_left, scores, False), c.low_match_thresh)
            matched_rows += [t_rest[m4[:, 0]]]
            matched_dets += [low_left[m4[:, 1]]]

        rows = np.concatenate(matched_rows).astype(int)
        dix = np.concatenate(matched_dets).astype(int)
        self._pred = None
        if len(rows):
            z = det_xywh[dix]
            zc = np.concatenate([z[:, :2] + z[:, 2:] / 2, z[:, 2:]], 1)
            self._update(rows, zc, scores[dix])
            self.last[rows] = z
            self.hits[rows] += 1
            self.since[rows] = 0
            promote = (self.state[rows] == TENTATIVE) & (self.hits[rows] >= c.min_hits)
            self.state[rows[promote]] = TRACKED
            self.state[rows[self.state[rows] == LOST]] = TRACKED
            out = self.mean[rows, :4] if c.use_kalman else zc
            out_xywh = np.concatenate([out[:, :2] - out[:, 2:] / 2, out[:, 2:]], 1)
            for i, s_, lab, b in zip(self.ids[rows].tolist(), scores[dix].tolist(),
                                     np.asarray(labels)[dix].astype(int).tolist(), out_xywh):
                tr = self.tracks[i]
                tr.frames.append(t)
                tr.boxes.append(b)
                tr.scores.append(s_)
                tr.label_votes[lab] = tr.label_votes.get(lab, 0.0) + s_
            if self.npts:  # fresh points inside the matched boxes
                self.pts[rows] = z[:, None, :2] + self._grid[None] * z[:, None, 2:]
                self.pvalid[rows] = gray is not None

        # unmatched: tracked → lost; tentative → removed (after a grace); lost too long → removed
        keep = np.ones(len(self.ids), bool)
        drop = np.flatnonzero((self.state == TENTATIVE) & (self.since > c.tentative_max_miss))
        keep[drop] = False
        for r in drop:
            self.removed_tentative.add(int(self.ids[r]))
        unmatched_tracked = (self.since > 0) & (self.state == TRACKED)
        self.state[unmatched_tracked] = LOST
        keep &= ~((self.state == LOST) & (self.since > c.max_lost))
        self._keep(keep)

        # births from leftover high detections
        born = left[un_left]
        born = born[scores[born] >= c.new_track_thresh]
        used = np.zeros(len(scores), bool)
        used[dix] = True
        used[born] = True
        rest_d = np.flatnonzero(~used & (scores >= c.low_thresh))
        self.leftovers.append((det_xywh[rest_d], scores[rest_d], labels[rest_d]))
        if len(born):
            self._birth(det_xywh[born], scores[born], labels[born], gray is not None, first=(t == 0))
        self._dedupe()
        if gray is not None:
            self._prev_gray = gray

    def _keep(self, keep: np.ndarray) -> None:
        for name in ("mean", "cov", "last", "ids", "state", "hits", "since", "start", "pts", "pvalid"):
            setattr(self, name, getattr(self, name)[keep])

    def _birth(self, z, scores, labels, have_points, first) -> None:
        c, t = self.cfg, self.frame
        n = len(z)
        zc = np.concatenate([z[:, :2] + z[:, 2:] / 2, z[:, 2:]], 1)
        mean = np.concatenate([zc, np.zeros((n, 4))], 1)
        ids = np.arange(self.next_id, self.next_id + n)
        self.next_id += n
        state = np.full(n, TRACKED if (first or c.min_hits <= 1) else TENTATIVE)
        pts = z[:, None, :2] + self._grid[None] * z[:, None, 2:] if self.npts else np.zeros((n, 0, 2))
        self.mean = np.concatenate([self.mean, mean])
        self.cov = np.concatenate([self.cov, self._init_cov(zc, c)])
        self.last = np.concatenate([self.last, z])
        self.ids = np.concatenate([self.ids, ids])
        self.state = np.concatenate([self.state, state])
        self.hits = np.concatenate([self.hits, np.ones(n, int)])
        self.since = np.concatenate([self.since, np.zeros(n, int)])
        self.start = np.concatenate([self.start, np.full(n, t)])
        self.pts = np.concatenate([self.pts, pts])
        self.pvalid = np.concatenate([self.pvalid, np.full((n, self.npts), have_points)])
        for i, b, s, lab in zip(ids, z, scores, labels):
            self.tracks[int(i)] = RawTrack(int(i), [t], [b.copy()], [float(s)], {int(lab): float(s)})

    def _dedupe(self) -> None:
        """ByteTrack's remove_duplicate_stracks: a tracked and a lost track on the same spot keep
        the one that has lived longer."""
        trk = np.flatnonzero(self.state == TRACKED)
        lost = np.flatnonzero(self.state == LOST)
        if not len(trk) or not len(lost):
            return
        boxes = self._pred_xywh()
        iou = _iou_xywh(boxes[trk], boxes[lost])
        pairs = np.argwhere(iou > self.cfg.duplicate_iou)
        if not len(pairs):
            return
        keep = np.ones(len(self.ids), bool)
        for a, b in pairs:
            ra, rb = trk[a], lost[b]
            age_a, age_b = self.frame - self.start[ra], self.frame - self.start[rb]
            keep[rb if age_a > age_b else ra] = False
        self._keep(keep)

    def finish(self) -> list[RawTrack]:
        """Tracks that were ever confirmed, with all their matched frames (birth included)."""
        return [tr for i, tr in sorted(self.tracks.items()) if i not in self.removed_tentative
                and (len(tr.frames) >= self.cfg.min_hits or tr.frames[0] == 0)]


def associate(detections: list[Detections], images=None, config: AssociationConfig | None = None) -> list[RawTrack]:
    """Convenience: run the associator over a list of per-frame detections (and frames)."""
    a = Associator(config)
    for i, d in enumerate(detections):
        a.update(d, None if images is None else images[i])
    return a.finish()


def per_frame_tracks(detections: list[Detections], min_score: float = 0.45) -> list[RawTrack]:
    """No association: every detection is a one-frame trajectory (the benchmark's floor)."""
    out, k = [], 1
    for t, d in enumerate(detections):
        for b, s, lab in zip(_to_xywh(d.boxes), d.scores, d.labels):
            if s >= min_score:
                out.append(RawTrack(k, [t], [b], [float(s)], {int(lab): float(s)}))
                k += 1
    return out


__all__ = ["AssociationConfig", "Associator", "RawTrack", "associate", "linear_assignment", "per_frame_tracks"]
