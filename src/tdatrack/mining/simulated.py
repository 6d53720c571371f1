"""A simulated night detector: ground-truth boxes corrupted the way a detector fails at
night, so mining (association, post-processing, crops) can be measured and used where no
detector that recognises the objects is available, e.g. on ``tdatrack synth`` scenes.

The failure model: missed frames in runs (a two-state Markov chain, ~25 % missed), center
and size jitter, scores spread low (~40 % under the 0.45 high threshold), small objects
missed more often and scored lower, partial boxes, shifted duplicates (NMS residue), clutter
boxes (Poisson, mostly low-scored) and one persistent false positive (a lamp).

A second, simpler model, :class:`NoiseModel` / :func:`simulate_noisy`, has one knob per failure
and nothing else: independent misses, scores from a named distribution, box jitter as a
fraction of the size, and uniformly placed false positives. The mining benchmark sweeps it (``benchmarks/mining.py --sweep``).
"""

from __future__ import annotations

import zlib
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..data.benchmarks import open_benchmark
from ..errors import TdaError
from .detections import Detections, Detector


def simulate_detections(gt: np.ndarray, size: tuple[int, int], rng: np.random.Generator,
                        lamp: np.ndarray | None = None) -> list[Detections]:
    """``gt``: (T, n, 4) xywh boxes of every object, NaN where hidden; ``size``: (W, H);
    ``lamp``: (T, 2) image positions of a persistent false positive (None: anywhere, fixed
    in the image). Returns one :class:`Detections` (class 0) per frame."""
    gt = np.asarray(gt, float)
    if gt.ndim == 2:
        gt = gt[:, None]
    T, n, _ = gt.shape
    W, H = size
    missed = np.zeros(n, bool)
    sizes = gt[..., 2:].reshape(-1, 2)
    sizes = sizes[np.isfinite(sizes).all(1) & (sizes > 0).all(1)]
    med = np.median(sizes, 0) if len(sizes) else np.array([W, H], float) * 0.05
    if lamp is None:
        lamp = np.tile(rng.uniform([0.1 * W, 0.1 * H], [0.9 * W, 0.9 * H]), (T, 1))
    out = []
    for t in range(T):
        boxes, scores = [], []
        for j in range(n):
            b = gt[t, j]
            if not (np.isfinite(b).all() and b[2] > 0 and b[3] > 0):
                missed[j] = False
                continue
            small = float(np.clip(1.0 - np.sqrt(b[2] * b[3]) / 30.0, 0, 0.5))  # tiny: harder
            missed[j] = rng.random() < (0.6 if missed[j] else 0.12) + 0.3 * small
            if missed[j]:
                continue
            w = b[2] * np.exp(rng.normal(0, 0.08))
            h = b[3] * np.exp(rng.normal(0, 0.08))
            cx = b[0] + b[2] / 2 + rng.normal(0, 0.06) * b[2]
            cy = b[1] + b[3] / 2 + rng.normal(0, 0.06) * b[3]
            if rng.random() < 0.05:  # a part of the object only
                w, h = w * 0.6, h * 0.6
            s = float(np.clip(rng.normal(0.55, 0.2) - 0.3 * small, 0.02, 0.99))
            boxes.append([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2])
            scores.append(s)
            if rng.random() < 0.05:  # NMS residue: a shifted duplicate
                d = np.array(boxes[-1]) + 0.25 * np.array([w, h, w, h]) * rng.normal(0, 1, 4)
                boxes.append([min(d[0], d[2]), min(d[1], d[3]), max(d[0], d[2]), max(d[1], d[3])])
                scores.append(s * 0.6)
        for _ in range(rng.poisson(1.5)):  # clutter: lamps, reflections, noise
            w, h = np.minimum(med * np.exp(rng.normal(0, 0.4, 2)), [W - 1, H - 1])
            x, y = rng.uniform(0, W - w), rng.uniform(0, H - h)
            boxes.append([x, y, x + w, y + h])
            scores.append(float(rng.uniform(0.3, 0.75) if rng.random() < 0.1 else rng.uniform(0.02, 0.4)))
        lx, ly = lamp[t]
        if 0 < lx < W and 0 < ly < H and rng.random() < 0.5:  # a lamp that looks like the class
            w, h = med * 0.9
            boxes.append([lx - w / 2, ly - h / 2, lx + w / 2, ly + h / 2])
            scores.append(float(rng.uniform(0.3, 0.6)))
        b = np.array(boxes, float).reshape(-1, 4)
        b[:, 0::2] = b[:, 0::2].clip(0, W)
        b[:, 1::2] = b[:, 1::2].clip(0, H)
        out.append(Detections(b, scores, np.zeros(len(scores))))
    return out


# score distributions of NoiseModel.scores: (low, high) of a uniform draw
SCORE_DISTRIBUTIONS = {"high": (0.6, 0.95), "low": (0.15, 0.45), "uniform": (0.15, 0.9)}


@dataclass(frozen=True)
class NoiseModel:
    """An independent detector's failures, one knob each: every visible object is missed with
    probability ``miss`` in each frame (independently); its score is uniform in the range that
    ``scores`` names (:data:`SCORE_DISTRIBUTIONS`) or in an explicit ``(low, high)``; its center
    moves by a normal of ``jitter`` x its width (height) and each side is scaled by
    exp(normal(0, ``jitter``)); ``fp`` false positives a frame (Poisson), uniform in the frame,
    sized like the objects (median size x exp(normal(0, 0.4))), scored uniform in
    [0.01, ``fp_max_score``]."""

    miss: float = 0.2
    scores: str | tuple[float, float] = "uniform"
    jitter: float = 0.08
    fp: float = 1.5
    fp_max_score: float = 0.5

    def __post_init__(self):
        if not 0 <= self.miss <= 1:
            raise TdaError(f"miss must be in [0, 1], got {self.miss}")
        if isinstance(self.scores, str) and self.scores not in SCORE_DISTRIBUTIONS:
            raise TdaError(f"scores must be one of {', '.join(SCORE_DISTRIBUTIONS)} or (low, high), "
                           f"got {self.scores!r}")
        if self.jitter < 0 or self.fp < 0:
            raise TdaError("jitter and fp must be 0 or more")

    @property
    def score_range(self) -> tuple[float, float]:
        if isinstance(self.scores, str):
            return SCORE_DISTRIBUTIONS[self.scores]
        lo, hi = self.scores
        return float(lo), float(hi)

    def describe(self) -> dict:
        return asdict(self)


def simulate_noisy(gt: np.ndarray, size: tuple[int, int], rng: np.random.Generator,
                   noise: NoiseModel | None = None) -> list[Detections]:
    """Detections of :class:`NoiseModel` from ``gt`` (T, n, 4) xywh boxes (NaN where hidden) in
    a (W, H) frame; one :class:`Detections` (class 0) per frame, boxes clipped to the frame."""
    noise = noise or NoiseModel()
    gt = np.asarray(gt, float)
    if gt.ndim == 2:
        gt = gt[:, None]
    T = gt.shape[0]
    W, H = size
    sizes = gt[..., 2:].reshape(-1, 2)
    sizes = sizes[np.isfinite(sizes).all(1) & (sizes > 0).all(1)]
    med = np.median(sizes, 0) if len(sizes) else np.array([W, H], float) * 0.05
    lo, hi = noise.score_range
    j = noise.jitter
    out = []
    for t in range(T):
        b = gt[t]
        vis = np.isfinite(b).all(1) & (b[:, 2] > 0) & (b[:, 3] > 0)
        b = b[vis]
        # every draw is made for every visible object, so one knob leaves the others' draws alone
        hit = rng.random(len(b)) >= noise.miss
        e = rng.normal(0, 1, (len(b), 4))
        s = rng.uniform(lo, hi, len(b))
        w, h = b[:, 2] * np.exp(j * e[:, 2]), b[:, 3] * np.exp(j * e[:, 3])
        cx = b[:, 0] + b[:, 2] / 2 + j * e[:, 0] * b[:, 2]
        cy = b[:, 1] + b[:, 3] / 2 + j * e[:, 1] * b[:, 3]
        boxes = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], 1)[hit]
        scores = s[hit]
        k = rng.poisson(noise.fp)
        if k:
            fw, fh = [np.minimum(med[i] * np.exp(rng.normal(0, 0.4, k)), (W - 1, H - 1)[i]) for i in (0, 1)]
            x, y = rng.uniform(0, W - fw), rng.uniform(0, H - fh)
            boxes = np.concatenate([boxes, np.stack([x, y, x + fw, y + fh], 1)])
            scores = np.concatenate([scores, rng.uniform(0.01, noise.fp_max_score, k)])
        boxes = boxes.reshape(-1, 4)
        boxes[:, 0::2] = boxes[:, 0::2].clip(0, W)
        boxes[:, 1::2] = boxes[:, 1::2].clip(0, H)
        out.append(Detections(boxes, scores, np.zeros(len(scores))))
    return out


class SimulatedDetector(Detector):
    """Detections simulated from a benchmark's ground truth (``--gt ROOT``): every frame of a
    video gets the failure model above, seeded by ``seed`` and the video's name, so the
    output does not depend on the order, sharding or workers of a mining run."""

    name = "simulated"
    needs_images = False

    def __init__(self, phrases, gt=None, seed: int = 0, **_):
        super().__init__(phrases)
        if not gt:
            raise TdaError("--detector simulated needs --gt ROOT (a benchmark with ground truth)")
        self.root = Path(gt)
        self.seed = int(seed)
        self.sequences = {s.name: s for s in open_benchmark(self.root)}
        self._video, self._frames = None, {}

    def describe(self) -> dict:
        return {"detector": self.name, "gt": str(self.root), "seed": self.seed}

    def check_video(self, video: str) -> None:
        if video not in self.sequences:
            raise TdaError(f"no ground truth for video {video!r} under --gt {self.root}")

    def _simulate(self, video: str, image=None) -> None:
        seq = self.sequences[video]
        if not seq.frames:
            raise TdaError(f"{self.root}: video {video!r} has no frames")
        if image is None:  # the image size bounds the boxes; mining passes the frame it read
            import cv2

            image = cv2.imread(str(seq.frames[0]), cv2.IMREAD_UNCHANGED)
            if image is None:
                raise TdaError(f"cannot read frame {seq.frames[0]}")
        h, w = image.shape[:2]
        rng = np.random.default_rng([self.seed, zlib.crc32(video.encode())])
        dets = simulate_detections(seq.gt, (w, h), rng)
        self._video = video
        self._frames = {p.stem: d for p, d in zip(seq.frames, dets)}

    def detect(self, image=None, video=None, frame=None) -> Detections:
        if video is None or frame is None:
            raise TdaError("simulated detections need the video and frame names")
        if video != self._video:
            self.check_video(video)
            self._simulate(video, image)
        d = self._frames.get(frame)
        if d is None:
            raise TdaError(f"video {video!r}: frame {frame!r} is not in the ground truth of {self.root}")
        return Detections(d.boxes.copy(), d.scores.copy(), d.labels.copy(), tuple(self.phrases))
