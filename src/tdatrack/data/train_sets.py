"""Training sets: videos → tracks → annotated frames, each frame served as a
511-pixel SiamFC context crop centred on the target (the official crop cache).

Readers:
* ``CropCache``: the official ``crop511`` cache + ``train.json`` (VID, GOT-10k, LaSOT,
  NAT pseudo-labels). Both layouts: ``<video>/<frame>.<track>.x.jpg`` (VID/GOT) and
  ``<video>/<track>/<frame>.00.x.jpg`` (NAT, ``tdatrack mine``).
* ``FrameSet``: any benchmark-layout folder (``tdatrack synth`` output, GOT-10k train,
  LaSOT, ...) read through :func:`tdatrack.data.benchmarks.open_benchmark`; the crop
  is cut from the full frame on the fly, exactly as the cache would hold it.

``build_crop_cache`` writes the cache from any reader (parallel, resumable).
"""

from __future__ import annotations

import json
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..errors import TdaError
from ..fileio import atomic_write_bytes, atomic_write_text
from ..tracking.crop import channel_mean, context_size, get_subwindow

CACHE_SIZE = 511  # side of a cached search crop
CACHE_EXEMPLAR = 127  # the context square s_z maps to this many cache pixels


@dataclass
class Track:
    frames: list[str]  # frame keys, in temporal order
    boxes: np.ndarray  # (N, 4) x1, y1, x2, y2 in original-image pixels


@dataclass
class Video:
    name: str
    tracks: dict[str, Track]


def box_in_cache(box_xyxy, context_amount: float = 0.5) -> np.ndarray:
    """Where the target lies in its own 511 cache crop."""
    x1, y1, x2, y2 = box_xyxy
    w, h = x2 - x1, y2 - y1
    s_z = context_size(w, h, context_amount)
    scale = CACHE_EXEMPLAR / s_z
    c = CACHE_SIZE // 2
    w, h = w * scale, h * scale
    return np.array([c - w / 2, c - h / 2, c + w / 2, c + h / 2])


def cache_crop(image: np.ndarray, box_xyxy, context_amount: float = 0.5) -> np.ndarray:
    x1, y1, x2, y2 = box_xyxy
    w, h = x2 - x1, y2 - y1
    s_z = context_size(w, h, context_amount)
    s_x = s_z * CACHE_SIZE / CACHE_EXEMPLAR
    center = (x1 + w / 2, y1 + h / 2)
    return get_subwindow(image, center, CACHE_SIZE, max(1, round(s_x)), channel_mean(image))


def _clean_tracks(videos: list[Video], source: str) -> list[Video]:
    """Drop boxes with w <= 0 or h <= 0, then empty tracks and empty videos."""
    out = []
    for v in videos:
        tracks = {}
        for tid, t in v.tracks.items():
            b = np.asarray(t.boxes, dtype=np.float64).reshape(-1, 4)
            ok = np.isfinite(b).all(1) & (b[:, 2] > b[:, 0]) & (b[:, 3] > b[:, 1])
            if ok.any():
                tracks[tid] = Track([f for f, k in zip(t.frames, ok) if k], b[ok])
        if tracks:
            out.append(Video(v.name, tracks))
    if not out:
        raise TdaError(f"{source}: no usable track (every box empty or invalid)")
    return out


class TrainSet:
    """Base: ``videos`` and ``crop(video, track, index) -> (511 crop, box in it)``."""

    name: str = ""
    videos: list[Video]

    def crop(self, video: Video, track: str, index: int) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError


class CropCache(TrainSet):
    def __init__(self, root: str | Path, anno: str | Path | None = None, name: str | None = None,
                 context_amount: float = 0.5):
        self.root = Path(root)
        if not self.root.is_dir():
            raise TdaError(f"crop cache root not found: {self.root}")
        anno = Path(anno) if anno else self.root.parent / "train.json"
        if not anno.is_file():
            anno = self.root / "train.json"
        if not anno.is_file():
            raise TdaError(f"crop cache index not found: {anno} (expected train.json next to {self.root})")
        try:
            index = json.loads(anno.read_text())
        except ValueError as exc:
            raise TdaError(f"{anno}: invalid JSON ({exc})") from None
        if not isinstance(index, dict):
            raise TdaError(f"{anno}: expected a mapping video → track → frame → box")
        self.name = name or self.root.parent.name
        self.context_amount = context_amount
        videos = []
        for vname, tracks in index.items():
            if not isinstance(tracks, dict):
                raise TdaError(f"{anno}: video {vname!r} must map track ids to frames")
            tr = {}
            for tid, frames in tracks.items():
                if not isinstance(frames, dict):
                    continue
                keys = sorted(k for k in frames if k.isdigit())
                try:
                    boxes = np.array([frames[k][:4] for k in keys], dtype=np.float64)
                except (TypeError, ValueError, IndexError):
                    raise TdaError(f"{anno}: video {vname!r} track {tid!r}: boxes must be [x1, y1, x2, y2]") from None
                tr[str(tid)] = Track(keys, boxes.reshape(-1, 4))
            videos.append(Video(vname, tr))
        self.videos = _clean_tracks(videos, str(anno))

    def path(self, video: str, track: str, frame: str) -> Path:
        flat = self.root / video / f"{frame}.{int(track):02d}.x.jpg" if track.isdigit() else None
        if flat is not None and flat.is_file():
            return flat
        return self.root / video / track / f"{frame}.00.x.jpg"

    def crop(self, video, track, index):
        t = video.tracks[track]
        path = self.path(video.name, track, t.frames[index])
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise TdaError(f"cannot read training crop {path}")
        return image, box_in_cache(t.boxes[index], self.context_amount)


class FrameSet(TrainSet):
    """Full frames + GT boxes (any benchmark layout); one track per sequence."""

    def __init__(self, root: str | Path, dataset: str | None = None, name: str | None = None,
                 context_amount: float = 0.5):
        from .benchmarks import open_benchmark

        self.root = Path(root)
        if not self.root.exists():
            raise TdaError(f"training data root not found: {self.root}")
        self.sequences = {s.name: s for s in open_benchmark(self.root, dataset)}
        self.name = name or self.root.name
        self.context_amount = context_amount
        videos = []
        for s in self.sequences.values():
            gt = s.gt.copy()
            gt[:, 2:] += gt[:, :2]
            videos.append(Video(s.name, {"00": Track([str(i) for i in range(len(gt))], gt)}))
        self.videos = _clean_tracks(videos, str(self.root))

    def crop(self, video, track, index):
        t = video.tracks[track]
        seq = self.sequences[video.name]
        image = seq.load_frame(int(t.frames[index]))
        box = t.boxes[index]
        return cache_crop(image, box, self.context_amount), box_in_cache(box, self.context_amount)


def open_train_set(kind: str, root: str, anno: str = "", dataset: str | None = None) -> TrainSet:
    if kind in ("crop_cache", "cache"):
        return CropCache(root, anno or None)
    if kind in ("frames", "benchmark", "synth"):
        return FrameSet(root, dataset)
    raise TdaError(f"unknown training set kind {kind!r} (known: crop_cache, frames)")


# ----------------------------------------------------------------------------- cache builder

def _crop_video(args):
    seq_root, dataset, name, out, context_amount = args
    from .benchmarks import open_benchmark

    seqs = {s.name: s for s in open_benchmark(seq_root, dataset)}
    seq = seqs[name]
    vdir = Path(out) / "crop511" / name
    vdir.mkdir(parents=True, exist_ok=True)
    frames = {}
    for i in range(len(seq)):
        x, y, w, h = seq.gt[i]
        if not (np.isfinite(seq.gt[i]).all() and w > 0 and h > 0):
            continue
        key = f"{i:06d}"
        box = [float(x), float(y), float(x + w), float(y + h)]
        frames[key] = box
        path = vdir / f"{key}.00.x.jpg"
        if path.is_file():
            continue  # resumable
        crop = cache_crop(seq.load_frame(i), box, context_amount)
        ok, buf = cv2.imencode(".jpg", crop)
        atomic_write_bytes(path, buf.tobytes())
    return name, {"00": frames} if frames else None


def build_crop_cache(root: str | Path, out: str | Path, dataset: str | None = None, workers: int = 1,
                     context_amount: float = 0.5, progress: bool = True) -> Path:
    """Write ``OUT/crop511/<video>/<frame>.00.x.jpg`` and ``OUT/train.json`` (written last)."""
    from tqdm import tqdm

    from .benchmarks import open_benchmark

    names = [s.name for s in open_benchmark(root, dataset)]
    out = Path(out)
    (out / "crop511").mkdir(parents=True, exist_ok=True)
    jobs = [(str(root), dataset, n, str(out), context_amount) for n in names]
    index = {}
    bar = tqdm(total=len(jobs), unit="video", disable=None if progress else True, desc="crop")
    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            for name, tracks in pool.map(_crop_video, jobs):
                if tracks:
                    index[name] = tracks
                bar.update(1)
    else:
        for job in jobs:
            name, tracks = _crop_video(job)
            if tracks:
                index[name] = tracks
            bar.update(1)
    bar.close()
    return atomic_write_text(out / "train.json", json.dumps(index))
