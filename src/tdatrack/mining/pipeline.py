"""Mining one video: detections of every frame → associated tracks → trajectories → its outputs."""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from ..errors import TdaError
from ..fileio import atomic_write_text, replace_dir
from .association import AssociationConfig, Associator
from .detectors import PrecomputedDetector, build_detector, write_detection_file
from .discovery import VideoFrames, VideoInput
from .gapfill import GapFillConfig, GapFiller
from .offline import OfflineAssociator, OfflineConfig, provenance_strings, source_counts
from .outputs import (contact_sheet, crops_and_thumbnails, fresh_dir, place_crops, track_index, training_frames,
                      write_contact_sheet, write_json)
from .prompts import PRESET_PROMPT, parse_prompt
from .trajectories import PostConfig, mot_lines, postprocess


@dataclass
class MineOptions:
    prompt: str | None = None  # None: the paper's preset
    detector: str = "grounding-dino"
    weights: str | None = None
    detections: str | None = None
    class_names: str | None = None
    device: str | None = None
    box_threshold: float | None = None
    text_threshold: float | None = None
    nms_iou: float | None = None
    tiles: int = 1  # yolox: also detect on a k x k grid of overlapping tiles (small, far objects)
    association: str = "offline"  # as `tdatrack mine`; or an online preset (AssociationConfig.preset)
    min_length: int = 10
    max_gap: int = 60  # post-processing: longest gap interpolated
    link_gap: int = OfflineConfig.link_gap  # --association offline: longest gap linked into one trajectory
    extrapolate: int = 10  # post-processing: frames each trajectory end may grow by
    # post-processing as the shipped models were mined: gaps filled in image coordinates
    legacy_post: bool = False
    crops: bool = True
    save_detections: bool = False
    contact_frames: int = 12
    gt: str | None = None  # simulated: the benchmark whose ground truth is corrupted
    sim_seed: int = 0  # simulated: the failure model's seed
    # --association offline only: the gap-filling tracker (gapfill.TRACKERS) and NanoTrack's folder
    gapfill: str = "ncc"
    gapfill_model: str | None = None

    def fingerprint(self) -> dict:
        """What the outputs depend on (not the device: results are meant to be the same). The
        offline association's options appear only when it is chosen, so a folder mined with
        another association before they existed resumes as it did."""
        d = asdict(self)
        d.pop("device")
        if self.association != "offline":
            for k in OFFLINE_OPTIONS:
                d.pop(k)
        for k in ("weights", "detections", "class_names", "gt", "gapfill_model"):
            if d.get(k):
                d[k] = str(Path(d[k]).resolve())
        return d


OFFLINE_OPTIONS = ("gapfill", "gapfill_model", "link_gap")


def offline_config(opts: MineOptions) -> OfflineConfig:
    """The offline association of ``--association offline``: tracklets linked across gaps of up to
    ``--link-gap`` frames, gaps of up to ``--max-gap`` inside a trajectory interpolated (longer
    ones stay holes), trajectories of at least ``--min-length``, ends grown by ``--extrapolate``."""
    return OfflineConfig(min_length=opts.min_length, max_gap=opts.max_gap, link_gap=opts.link_gap,
                         extrapolate=opts.extrapolate)


_FILLER_CACHE: dict = {}


def gap_filler_for(opts: MineOptions) -> GapFiller | None:
    """The gap filler the options name (None: ``--gapfill none``), built once per process."""
    if opts.gapfill == "none":
        return None
    key = (opts.gapfill, opts.gapfill_model, opts.device)
    if key not in _FILLER_CACHE:
        _FILLER_CACHE.clear()
        _FILLER_CACHE[key] = GapFiller(GapFillConfig(tracker=opts.gapfill, model_dir=opts.gapfill_model,
                                                     device=opts.device))
    return _FILLER_CACHE[key]


_DETECTOR_CACHE: dict = {}


def detector_for(opts: MineOptions):
    """The detector the options name, built once per process (the last one is kept)."""
    key = json.dumps(opts.fingerprint(), sort_keys=True)
    if key not in _DETECTOR_CACHE:
        phrases = parse_prompt(PRESET_PROMPT if opts.prompt is None else opts.prompt)
        _DETECTOR_CACHE.clear()
        _DETECTOR_CACHE[key] = build_detector(opts.detector, phrases, weights=opts.weights,
                                              detections=opts.detections, device=opts.device,
                                              box_threshold=opts.box_threshold, text_threshold=opts.text_threshold,
                                              nms_iou=opts.nms_iou, class_names=opts.class_names,
                                              tiles=opts.tiles, gt=opts.gt, seed=opts.sim_seed)
    return _DETECTOR_CACHE[key]


def mine_video(video: VideoInput, opts: MineOptions, out: Path, detector=None, on_frame=None) -> dict:
    """Mine one video; returns its part (also written to parts/<video>.json, last)."""
    det = detector or detector_for(opts)
    if hasattr(det, "check_video"):  # file-backed detectors: the video must be there
        det.check_video(video.name)
    phrases = det.phrases
    frames = VideoFrames(video)
    n_hint = len(frames)
    offline = opts.association == "offline"
    associator = (OfflineAssociator(offline_config(opts)) if offline
                  else Associator(AssociationConfig.preset(opts.association)))
    filler = gap_filler_for(opts) if offline else None
    det_dir = fresh_dir(out / "detections" / f".{video.name}.partial") if opts.save_detections else None
    t_det = t_assoc = 0.0
    n_frames = n_dets = with_dets = 0
    size = None
    for i, name, image in frames:
        if size is None:
            size = (image.shape[1], image.shape[0])
        t0 = time.perf_counter()
        d = det.detect(image, video=video.name, frame=name)
        t1 = time.perf_counter()
        associator.update(d, image)
        t_assoc += time.perf_counter() - t1
        t_det += t1 - t0
        n_frames += 1
        n_dets += len(d)
        with_dets += bool(len(d))
        if det_dir is not None:
            write_detection_file(det_dir / f"{name}.txt", d)
        if on_frame:
            on_frame()
    if n_frames == 0:
        raise TdaError(f"video {video.name!r} has no frames")
    t1 = time.perf_counter()
    gap_stats = None
    if offline:
        trajs = associator.trajectories(size, n_frames)
        t_post = time.perf_counter() - t1
        if filler is not None:  # a second pass: the gaps tracked forwards and backwards
            gap_stats = filler.fill(trajs, VideoFrames(video))
        t_gap = time.perf_counter() - t1 - t_post
    else:
        kept = dict(min_length=opts.min_length, max_gap=opts.max_gap, extrapolate=opts.extrapolate)
        if opts.association == "official":
            post = PostConfig.none()
        else:
            post = PostConfig.legacy(**kept) if opts.legacy_post else PostConfig(**kept)
        trajs = postprocess(associator.finish(), size, post, associator.camera, associator.leftovers)
        t_post = time.perf_counter() - t1

    # second pass: crops and the contact sheet's thumbnails
    t2 = time.perf_counter()
    crop_tmp, thumbs, brightened = crops_and_thumbnails(video, trajs, n_frames, out, opts.crops, opts.contact_frames)
    t_crop = time.perf_counter() - t2

    index = track_index(trajs)
    # outputs in order; the part file last
    atomic_write_text(out / "tracks" / f"{video.name}.txt", mot_lines(trajs))
    place_crops(out, video.name, crop_tmp)
    title = f"{video.name}: {len(trajs)} trajectories, prompt {' . '.join(phrases)!r}, {det.name}"
    write_contact_sheet(out / "contact" / f"{video.name}.png",
                        contact_sheet(thumbs, trajs, n_frames, title, phrases, brightened))
    if det_dir is not None:
        replace_dir(det_dir, out / "detections" / video.name)
    classes: dict[str, int] = {}
    for t in trajs:
        name = phrases[t.label] if 0 <= t.label < len(phrases) else "unknown"
        classes[name] = classes.get(name, 0) + 1
    lengths = [len(t) for t in trajs]
    # train.json and the crops hold the frames of the trust rule (outputs.training_frames: every
    # frame of an online trajectory; of an offline one, the detected and the agreeing tracked)
    n_train = sum(int(training_frames(t).sum()) for t in trajs)
    part = {
        "video": video.name, "source": str(video.path), "frames": n_frames, "size": list(size),
        "frames_with_detections": with_dets, "detections": n_dets, "trajectories": len(trajs),
        "lengths": lengths, "classes": classes, "empty": not trajs,
        "crops": n_train if crop_tmp is not None else 0,
        "seconds": {"detect": round(t_det, 3), "associate": round(t_assoc, 3), "postprocess": round(t_post, 3),
                    "crops_and_sheet": round(t_crop, 3)},
        "detector_fps": round(n_frames / t_det, 2) if t_det > 0 else None,
        "association_fps": round(n_frames / t_assoc, 1) if t_assoc > 0 else None,
        "missing_detection_files": getattr(det, "missing", 0) if isinstance(det, PrecomputedDetector) else 0,
        "frame_count_hint": n_hint,
        "index": index,
    }
    if offline:
        part["frames_by_source"] = source_counts(trajs)  # each frame's provenance
        part["trusted_frames"] = n_train
        part["provenance"] = provenance_strings(trajs)
        part["confidence"] = {f"{t.track_id:02d}": round(float(t.confidence), 4) for t in trajs}
        part["gapfill"] = gap_stats.as_dict() if gap_stats is not None else {"tracker": "none"}
        part["seconds"]["gapfill"] = round(t_gap, 3)
    if isinstance(det, PrecomputedDetector):
        det.missing = 0
    write_json(out / "parts" / f"{video.name}.json", part)
    (out / "failed" / f"{video.name}.json").unlink(missing_ok=True)
    return part


__all__ = ["MineOptions", "detector_for", "gap_filler_for", "mine_video", "offline_config"]
