"""Gap filling by single-object tracking: the frames a detector missed inside a trajectory.

NetTrack's fine stage, offline: across each gap between two detections of a trajectory (frames
``a`` and ``b``, every frame between them missed), a single-object tracker follows the object
**forwards** from the box at ``a`` and, afresh, **backwards** from the box at ``b``. At each
frame ``t`` of the gap the two boxes are blended in center and log size, each weighted by its
closeness to its own end (the forward box by (b - t) / (b - a)); where they agree (IoU ≥
``agree_iou``) the frame is ``tracked`` and trusted, where they do not (one pass drifted, the
object is hidden) the trajectory keeps its interpolated box and the frame stays
``interpolated``, untrusted. Gaps longer than ``max_gap`` frames are left interpolated.

The tracker is pluggable (:func:`make_tracker`): ``ncc`` (the default: normalised
cross-correlation template matching of the end's patch around a constant-velocity guess; no
model), an OpenCV peer (``kcf``, ``csrt``, ``mil``), the project's NanoTracker on NanoTrack's two
ONNX files (``nanotrack``: ``NanoTracker.from_onnx``; ``nanotrack-cv``: OpenCV's TrackerNano on
them) or ``none``. Each needs ``init(image, xywh)`` and ``track(image) -> (xywh, score)``. On the
mining benchmark's night scenes (benchmarks/mining.py, validation scenes) every one of them
tracks ~85 % of the gap frames with agreeing passes, and those frames' boxes are as good as the
detections (IoU ≥ 0.5 with the ground truth 97 % of the time, the disagreeing rest 50-75 %);
they differ in speed: ncc ~500-1700 gap frames/s per object on 2 cores, kcf ~150-640, the
NanoTracks ~30-37, csrt ~8 (two inits a gap dominate its short gaps). Hence the default.

The frames are read once, in order (:meth:`GapFiller.fill` takes any iterable of
``(index, image)``): a gap's frames are held until its last one is read, then both passes run
and they are let go, so memory holds at most ``max_gap + 2`` frames.
"""

from __future__ import annotations

import time
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..boxes import iou_rows
from ..errors import TdaError
from ..threads import torch_threads
from ..tracking.nano_tracker import NanoTracker
from ..tracking.peers import OpenCVTracker
from .offline import DETECTED, INTERPOLATED, TRACKED

TRACKERS = ("ncc", "kcf", "csrt", "mil", "nanotrack", "nanotrack-cv", "none")
NANOTRACK_FILES = ("nanotrack_backbone_sim.onnx", "nanotrack_head_sim.onnx")


def find_nanotrack(model_dir: str | Path | None) -> tuple[Path, Path] | None:
    """NanoTrack's two ONNX files under ``model_dir`` (searched recursively), or None."""
    if model_dir is None or not Path(model_dir).is_dir():
        return None
    found = []
    for name in NANOTRACK_FILES:
        hits = sorted(Path(model_dir).rglob(name))
        if not hits:
            return None
        found.append(hits[0])
    return found[0], found[1]


class NCCTracker:
    """Template matching: the init box's gray patch (with a margin of ``context`` x its size)
    searched by normalised cross-correlation in a window of ``search`` x its size around the
    constant-velocity guess; the box keeps its size. Score: the correlation peak. Patches over
    ``max_side`` pixels are matched shrunk by an integer factor (a 300-px person costs what a
    48-px one does)."""

    wants_gray = True  # the gap filler hands it gray frames, converted once

    def __init__(self, context: float = 0.25, search: float = 2.5, min_side: int = 6, max_side: int = 48):
        self.context, self.search, self.min_side, self.max_side = context, search, min_side, max_side
        self.tmpl = None

    @staticmethod
    def _gray(image):
        return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)

    def init(self, image, box) -> None:
        g = self._gray(image)
        x, y, w, h = (float(v) for v in box)
        self.size = np.array([w, h])
        self.center = np.array([x + w / 2, y + h / 2])
        self.vel = np.zeros(2)
        side = np.maximum(self.size * (1 + 2 * self.context), self.min_side)
        self.k = max(1, int(np.ceil(side.max() / self.max_side)))
        self.tmpl, origin = self._region(g, self.center, side)
        self._tmpl_offset = self.center - origin  # the box center inside the template (frame pixels)

    def track(self, image):
        if self.tmpl is None:
            raise TdaError("track called before init")
        g = self._gray(image)
        guess = self.center + self.vel
        th, tw = self.tmpl.shape
        side = np.maximum(self.size * self.search, [tw * self.k, th * self.k]) + [tw * self.k, th * self.k]
        region, origin = self._region(g, guess, side)
        r = cv2.matchTemplate(region, self.tmpl, cv2.TM_CCOEFF_NORMED)
        _, peak, _, loc = cv2.minMaxLoc(r)
        # the template's center where it matched best, in frame pixels (its offset from the
        # template's own corner is what it was cut with)
        new = origin + self.k * np.array(loc, np.float64) + self._tmpl_offset
        self.vel = 0.5 * self.vel + 0.5 * (new - self.center)
        self.center = new
        w, h = self.size
        return (float(new[0] - w / 2), float(new[1] - h / 2), float(w), float(h)), float(peak)

    def _region(self, g, center, side):
        """The window of ``side`` around ``center`` (replicated borders; its sides a multiple of the
        shrink factor, then shrunk by it) and its top-left corner in frame pixels."""
        k = self.k
        H, W = g.shape
        sw, sh = (k * max(1, round(v / k)) for v in side)
        x1, y1 = round(center[0] - sw / 2), round(center[1] - sh / 2)
        x2, y2 = x1 + sw, y1 + sh
        pad = max(0, -x1, -y1, x2 - W, y2 - H)
        if pad:
            g = cv2.copyMakeBorder(g, pad, pad, pad, pad, cv2.BORDER_REPLICATE)
        patch = g[y1 + pad:y2 + pad, x1 + pad:x2 + pad]
        if k > 1:
            patch = cv2.resize(patch, (sw // k, sh // k), interpolation=cv2.INTER_AREA)
        return patch.astype(np.float32), np.array([x1, y1], np.float64)


def make_tracker(name: str = "ncc", model_dir: str | Path | None = None, device: str | None = None):
    """(the name, a single-object tracker) for ``name`` (:data:`TRACKERS`); one instance serves
    every pass (each begins with ``init``). None for ``none``."""
    name = name.lower()
    if name not in TRACKERS:
        raise TdaError(f"unknown gap-filling tracker {name!r} (known: {', '.join(TRACKERS)})")
    if name == "none":
        return name, None
    if name == "ncc":
        return name, NCCTracker()
    if name in ("nanotrack", "nanotrack-cv"):
        files = find_nanotrack(model_dir)
        if files is None:
            raise TdaError(f"--gapfill {name} needs {' and '.join(NANOTRACK_FILES)} under --gapfill-model "
                           f"(got {model_dir})")
        if name == "nanotrack-cv":  # OpenCV's own TrackerNano on the same two files
            return name, OpenCVTracker("nanotrack", model_dir)
        return name, NanoTracker.from_onnx(*files, device=device or "cpu")
    return name, OpenCVTracker(name)


@dataclass
class GapFillConfig:
    tracker: str = "ncc"
    model_dir: str | None = None  # NanoTrack's ONNX files
    agree_iou: float = 0.5  # forward and backward boxes agreeing at least this much: tracked
    max_gap: int = 30  # longer gaps stay interpolated
    device: str | None = None


@dataclass
class GapFillStats:
    tracker: str = "none"
    gaps: int = 0
    frames: int = 0  # gap frames both passes ran over
    tracked: int = 0  # of which the passes agreed
    seconds: float = 0.0  # in the trackers
    skipped_long: int = 0  # gaps over max_gap
    cpu_seconds: float = 0.0  # the process's CPU time in the trackers (all its threads)

    @property
    def fps(self) -> float | None:
        """Gap frames filled per second per object (both passes, inits included)."""
        return self.frames / self.seconds if self.seconds > 0 else None

    @property
    def cpu_fps(self) -> float | None:
        """The same per second of the process's CPU time: what a machine shared with other work
        does not change (a lower bound of the wall-clock rate on an idle machine of these cores)."""
        return self.frames / self.cpu_seconds if self.cpu_seconds > 0 else None

    def as_dict(self) -> dict:
        return {"tracker": self.tracker, "gaps": self.gaps, "frames": self.frames, "tracked": self.tracked,
                "seconds": round(self.seconds, 3), "skipped_long": self.skipped_long,
                "fps_per_object": round(self.fps, 1) if self.fps else None}


def _states(boxes: np.ndarray) -> np.ndarray:
    """(n, 4) x, y, w, h → (n, 4) center and log size (sizes floored at 1e-3)."""
    return np.concatenate([boxes[:, :2] + boxes[:, 2:] / 2, np.log(np.maximum(boxes[:, 2:], 1e-3))], 1)


def blend(fwd, bwd, a: int, b: int, agree_iou: float):
    """Per frame t = a+1 .. b-1 of a gap: the blended box (center and log size, the forward box
    weighted by (b - t) / (b - a)), and whether the two passes agree (IoU ≥ ``agree_iou``)."""
    fwd = np.asarray(fwd, np.float64).reshape(-1, 4)
    bwd = np.asarray(bwd, np.float64).reshape(-1, 4)
    wb = ((np.arange(a + 1, b) - a) / (b - a))[:, None]
    s = (1 - wb) * _states(fwd) + wb * _states(bwd)
    wh = np.exp(s[:, 2:])
    return np.concatenate([s[:, :2] - wh / 2, wh], 1), iou_rows(fwd, bwd) >= agree_iou


class GapFiller:
    """``fill(trajectories, frames)``: the gaps of trajectories with a ``source`` (the offline
    association's) tracked forwards and backwards; boxes and provenance changed in place."""

    def __init__(self, config: GapFillConfig | None = None, tracker=None):
        self.cfg = config or GapFillConfig()
        if tracker is not None:
            self.name, self.tracker = getattr(tracker, "name", type(tracker).__name__), tracker
        else:
            self.name, self.tracker = make_tracker(self.cfg.tracker, self.cfg.model_dir, self.cfg.device)

    def gaps(self, trajs) -> list[tuple[int, int, int, int, int]]:
        """(trajectory, index of a, index of b, frame a, frame b) of every gap: a run of frames
        not detected between two detected ones, consecutive in the trajectory."""
        out = []
        for k, tr in enumerate(trajs):
            src = getattr(tr, "source", None)
            if src is None:
                continue
            idx = np.flatnonzero(np.asarray(src) == DETECTED)
            f = np.asarray(tr.frames)
            for i, j in zip(idx[:-1], idx[1:]):
                if j - i > 1 and f[j] - f[i] == j - i:  # frames between, none missing from the trajectory
                    out.append((k, int(i), int(j), int(f[i]), int(f[j])))
        return out

    def _pass(self, frames, start_box, order) -> list:
        self.tracker.init(frames[order[0]], tuple(float(v) for v in start_box))
        return [np.asarray(self.tracker.track(frames[t])[0], np.float64) for t in order[1:]]

    def fill(self, trajs, frames) -> GapFillStats:
        """``frames``: an iterable of (index, image) in increasing index order (``enumerate`` of a
        list, ``VideoFrames`` minus the names)."""
        stats = GapFillStats(self.name)
        if self.tracker is None:
            return stats
        todo = []
        for g in self.gaps(trajs):
            if g[4] - g[3] - 1 > self.cfg.max_gap:
                stats.skipped_long += 1
            else:
                todo.append(g)
        if not todo:
            return stats
        # NanoTrack's tiny crops gain nothing from torch's threads, and on a busy 2-core machine
        # their spinning costs a hundredfold: one thread while gaps are filled
        with torch_threads(1) if isinstance(self.tracker, NanoTracker) else nullcontext():
            self._fill_all(trajs, todo, frames, stats)
        return stats

    def _fill_all(self, trajs, todo, frames, stats: GapFillStats) -> None:
        gray = getattr(self.tracker, "wants_gray", False)
        todo.sort(key=lambda g: g[4])
        need = np.zeros(max(g[4] for g in todo) + 1, np.int64)  # gaps still needing each frame
        for g in todo:
            need[g[3]:g[4] + 1] += 1
        buf: dict[int, np.ndarray] = {}
        pos = 0
        for item in frames:
            i, image = item[0], item[-1]
            if i >= len(need):
                break
            if need[i]:
                buf[i] = (cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if gray and image.ndim == 3 else image)
            while pos < len(todo) and todo[pos][4] == i:
                self._fill_gap(trajs, todo[pos], buf, stats)
                need[todo[pos][3]:todo[pos][4] + 1] -= 1
                pos += 1
            for j in [j for j in buf if need[j] == 0]:
                del buf[j]
            if pos == len(todo):
                break

    def _fill_gap(self, trajs, gap, buf, stats: GapFillStats) -> None:
        k, ia, ib, a, b = gap
        tr = trajs[k]
        t0, c0 = time.perf_counter(), time.process_time()
        fwd = self._pass(buf, tr.boxes[ia], list(range(a, b)))
        bwd = self._pass(buf, tr.boxes[ib], list(range(b, a, -1)))[::-1]
        stats.seconds += time.perf_counter() - t0
        stats.cpu_seconds += time.process_time() - c0
        boxes, agree = blend(fwd, bwd, a, b, self.cfg.agree_iou)
        H, W = buf[a].shape[:2]
        x1, y1 = np.clip(boxes[:, 0], 0, W), np.clip(boxes[:, 1], 0, H)
        x2, y2 = np.clip(boxes[:, 0] + boxes[:, 2], 0, W), np.clip(boxes[:, 1] + boxes[:, 3], 0, H)
        boxes = np.stack([x1, y1, x2 - x1, y2 - y1], 1)
        agree &= (boxes[:, 2] > 0) & (boxes[:, 3] > 0)
        stats.gaps += 1
        stats.frames += b - a - 1
        stats.tracked += int(agree.sum())
        sl = np.arange(ia + 1, ib)
        tr.boxes[sl[agree]] = boxes[agree]
        tr.source[sl] = np.where(agree, TRACKED, INTERPOLATED)


__all__ = ["TRACKERS", "GapFillConfig", "GapFillStats", "GapFiller", "NCCTracker", "blend",
           "find_nanotrack", "make_tracker"]
