"""The mining pipeline: videos → detections → trajectories → training crops, index and report.

Output folder (``OUT``)::

    mine.json                      the options (a resumed or sharded run must use the same ones)
    tracks/<video>.txt             MOT: frame (1-based), id, x, y, w, h, score, -1, -1, -1
    crop511/<video>/<id>/<frame:06d>.00.x.jpg   511 px search crops, context 0.5 (spec §5.1)
    contact/<video>.png            a contact sheet: sampled frames with the trajectories drawn
    detections/<video>/<frame>.txt (with --save-detections) the official per-frame format
    parts/<video>.json             per-video index + statistics; written last for that video
    failed/<video>.json            the error of a video that failed (the others go on)
    shards/<K>-of-<N>.json         what shard K did (sharded runs)
    train.json                     video → track id → frame ("%06d", 0-based) → [x1, y1, x2, y2]
    report.json, report.md         mining statistics; written last: a killed run never looks done

Track ids are the same number everywhere: MOT id k, crop folder and train.json key "%02d" % k.
Frame keys and crop names count frames from 0 in the video's order (the official NAT
convention); MOT frames count from 1. Boxes in train.json are original-image pixels,
x2 = x + w, rounded to 0.01 px.
"""

from __future__ import annotations

import json
import os
import shutil
import time
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..errors import TdaError
from ..fileio import atomic_write_text

VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".m4v", ".webm", ".mpg", ".mpeg", ".wmv", ".flv", ".ts")
CROP_SIZE, EXEMPLAR, CONTEXT = 511, 127, 0.5


# ----------------------------------------------------------------------------- inputs


@dataclass(frozen=True)
class VideoInput:
    name: str
    path: Path
    kind: str  # "frames" (a folder of images) or "file" (a video file)


def _has_images(folder: Path) -> bool:
    from ..data.video import IMAGE_SUFFIXES

    return any(p.suffix.lower() in IMAGE_SUFFIXES and p.is_file() for p in folder.iterdir())


def discover_videos(paths: list[str | Path]) -> list[VideoInput]:
    """Each path is a video file, a frame folder, or a folder of those (one level)."""
    if not paths:
        raise TdaError("give --videos DIR or FILES")
    out: list[VideoInput] = []
    for raw in paths:
        p = Path(raw)
        if p.is_file():
            if p.suffix.lower() not in VIDEO_SUFFIXES:
                raise TdaError(f"--videos {p}: not a video file ({', '.join(VIDEO_SUFFIXES)}) nor a folder")
            out.append(VideoInput(p.stem, p, "file"))
        elif p.is_dir():
            if _has_images(p):
                out.append(VideoInput(p.name, p, "frames"))
                continue
            found = []
            for child in sorted(p.iterdir()):
                if child.name.startswith("."):
                    continue
                if child.is_dir():
                    found.append(VideoInput(child.name, child, "frames"))  # an empty one fails, named
                elif child.suffix.lower() in VIDEO_SUFFIXES:
                    found.append(VideoInput(child.stem, child, "file"))
            if not found:
                raise TdaError(f"--videos {p}: no images, frame folders or video files in it")
            out.extend(found)
        else:
            raise TdaError(f"--videos {p}: no such file or folder")
    names = [v.name for v in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise TdaError(f"two inputs have the same video name: {', '.join(dup)} (output folders are named by video)")
    return sorted(out, key=lambda v: v.name)


def parse_shard(text: str | None) -> tuple[int, int] | None:
    """'K/N' → (K, N), K counted from 0 (0 ≤ K < N), as array-job indices usually are."""
    if text is None:
        return None
    try:
        k, n = (int(v) for v in str(text).split("/"))
    except ValueError:
        raise TdaError(f"--shard must be K/N (e.g. 0/4), got {text!r}") from None
    if n < 1 or not 0 <= k < n:
        raise TdaError(f"--shard {text}: need 0 <= K < N")
    return k, n


def shard_videos(videos: list[VideoInput], shard: tuple[int, int] | None) -> list[VideoInput]:
    """Round-robin over the sorted names: every machine must be given the same --videos."""
    if shard is None:
        return videos
    k, n = shard
    return [v for i, v in enumerate(sorted(videos, key=lambda v: v.name)) if i % n == k]


class _Frames:
    """Frames of a video with their names (image stems; %06d from 1 for video files)."""

    def __init__(self, video: VideoInput):
        from ..data.video import FrameSource

        self.video = video
        if video.kind == "frames":
            self.source = FrameSource(frames=video.path)
            self.names = [p.stem for p in self.source.files]
        else:
            self.source = FrameSource(video=video.path)
            self.names = None

    def __len__(self) -> int:
        return len(self.source)

    def __iter__(self):
        size = None
        try:
            for i, image in enumerate(self.source):
                if size is None:
                    size = image.shape[:2]
                elif image.shape[:2] != size:
                    raise TdaError(f"video {self.video.name!r}: frame {i + 1} is {image.shape[1]}x{image.shape[0]}, "
                                   f"the first was {size[1]}x{size[0]}")
                yield i, (self.names[i] if self.names else f"{i + 1:06d}"), image
        finally:
            self.source.close()


# ----------------------------------------------------------------------------- options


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
    association: str = "tdatrack"
    min_length: int = 10
    max_gap: int = 60  # post-processing: longest gap interpolated
    extrapolate: int = 10  # post-processing: frames each trajectory end may grow by
    # post-processing as the shipped models were mined: gaps filled in image coordinates
    legacy_post: bool = False
    crops: bool = True
    save_detections: bool = False
    contact_frames: int = 12
    gt: str | None = None  # simulated: the benchmark whose ground truth is corrupted
    sim_seed: int = 0  # simulated: the failure model's seed

    def fingerprint(self) -> dict:
        """What the outputs depend on (not the device: results are meant to be the same)."""
        d = asdict(self)
        d.pop("device")
        for k in ("weights", "detections", "class_names", "gt"):
            if d[k]:
                d[k] = str(Path(d[k]).resolve())
        return d


_DETECTOR_CACHE: dict = {}


def _detector(opts: MineOptions):
    from .detectors import build_detector
    from .prompts import PRESET_PROMPT, parse_prompt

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


# ----------------------------------------------------------------------------- file helpers


def _atomic_json(path: Path, data) -> None:
    atomic_write_text(path, json.dumps(data, indent=1, sort_keys=True) + "\n")


def _replace_dir(tmp: Path, final: Path) -> None:
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)


def _fresh_dir(path: Path) -> Path:
    if path.exists():
        shutil.rmtree(path)
    path.mkdir(parents=True)
    return path


def _imwrite(path: Path, image, params=()) -> None:
    import cv2

    ok, buf = cv2.imencode(path.suffix, image, list(params))
    if not ok:  # pragma: no cover
        raise TdaError(f"cannot encode {path}")
    path.write_bytes(buf.tobytes())


# ----------------------------------------------------------------------------- one video


def _crop(image, box):
    """The 511 search crop around a box (spec §5.1): side s_z·511/127, the frame's mean as padding."""
    import cv2

    from ..tracking.crop import context_size, get_subwindow

    x, y, w, h = (float(v) for v in box)
    s_x = context_size(w, h, CONTEXT) * CROP_SIZE / EXEMPLAR
    pad = np.array(cv2.mean(image)[:3])
    return get_subwindow(image, (x + w / 2, y + h / 2), CROP_SIZE, max(1, round(s_x)), pad)


def _display(image, width: int):
    """A thumbnail; dark (night) frames are brightened with a gamma for a person to see them."""
    import cv2

    h, w = image.shape[:2]
    thumb = cv2.resize(image, (width, max(1, round(h * width / w))), interpolation=cv2.INTER_AREA)
    mean = float(thumb.mean())
    if mean < 70:
        gamma = np.log(110 / 255) / np.log(max(mean, 1.0) / 255)
        lut = np.clip(((np.arange(256) / 255.0) ** gamma) * 255, 0, 255).astype(np.uint8)
        thumb = cv2.LUT(thumb, lut)
    return thumb, width / w, mean < 70


def _color(track_id: int) -> tuple[int, int, int]:
    import colorsys

    r, g, b = colorsys.hsv_to_rgb((track_id * 0.618034) % 1.0, 0.85, 1.0)
    return int(b * 255), int(g * 255), int(r * 255)


def _contact_sheet(thumbs, trajs, n_frames, title, phrases, brightened) -> np.ndarray:
    """Thumbnails in a grid (4 wide), then a timeline: one row per trajectory, solid where a
    detection was matched, thin where interpolated."""
    import cv2

    cols = 4
    tw = thumbs[0][1].shape[1] if thumbs else 400
    th = thumbs[0][1].shape[0] if thumbs else 225
    rows = max(1, -(-len(thumbs) // cols))
    show = trajs[:40]
    line_h = 14
    header = 34
    timeline = 20 + line_h * max(1, len(show)) + 10
    sheet = np.full((header + rows * (th + 4) + timeline, cols * (tw + 4) + 4, 3), 30, np.uint8)
    note = " (frames brightened for display)" if brightened else ""
    cv2.putText(sheet, f"{title}{note}", (8, 23), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (235, 235, 235), 1, cv2.LINE_AA)
    for k, (fi, img) in enumerate(thumbs):
        r, c = divmod(k, cols)
        y0, x0 = header + r * (th + 4), 4 + c * (tw + 4)
        sheet[y0:y0 + img.shape[0], x0:x0 + img.shape[1]] = img
    ty = header + rows * (th + 4) + 14
    cv2.putText(sheet, f"trajectories over {n_frames} frames" if trajs else "no trajectory: nothing was found",
                (8, ty), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (220, 220, 220), 1, cv2.LINE_AA)
    left, right = 110, sheet.shape[1] - 10
    span = max(n_frames - 1, 1)
    for i, t in enumerate(show):
        y = ty + 8 + i * line_h
        col = _color(t.track_id)
        name = phrases[t.label] if 0 <= t.label < len(phrases) else "?"
        cv2.putText(sheet, f"{t.track_id:02d} {name}"[:14], (8, y + 9), cv2.FONT_HERSHEY_SIMPLEX, 0.38, col, 1,
                    cv2.LINE_AA)
        xs = left + (np.asarray(t.frames) / span * (right - left)).astype(int)
        for x, obs in zip(xs, t.observed):
            cv2.line(sheet, (int(x), y + (1 if obs else 4)), (int(x), y + (9 if obs else 6)), col, 1)
    return sheet


def mine_video(video: VideoInput, opts: MineOptions, out: Path, detector=None, on_frame=None) -> dict:
    """Mine one video; returns its part (also written to parts/<video>.json, last)."""
    import cv2

    from .association import AssociationConfig, Associator
    from .detectors import PrecomputedDetector, write_detection_file
    from .trajectories import PostConfig, mot_lines, postprocess

    det = detector or _detector(opts)
    if hasattr(det, "check_video"):  # file-backed detectors: the video must be there
        det.check_video(video.name)
    phrases = det.phrases
    frames = _Frames(video)
    n_hint = len(frames)
    associator = Associator(AssociationConfig.preset(opts.association))
    official = opts.association == "official"
    kept = dict(min_length=opts.min_length, max_gap=opts.max_gap, extrapolate=opts.extrapolate)
    if official:
        post = PostConfig.none()
    else:
        post = PostConfig.legacy(**kept) if opts.legacy_post else PostConfig(**kept)
    det_dir = _fresh_dir(out / "detections" / f".{video.name}.partial") if opts.save_detections else None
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
    trajs = postprocess(associator.finish(), size, post, associator.camera, associator.leftovers)
    t_post = time.perf_counter() - t1

    # second pass: crops and the contact sheet's thumbnails
    t2 = time.perf_counter()
    by_frame: dict[int, list] = {}
    for t in trajs:
        for f, b in zip(t.frames, t.boxes):
            by_frame.setdefault(int(f), []).append((t.track_id, b))
    k = max(1, min(opts.contact_frames, n_frames))
    sample = set(np.linspace(0, n_frames - 1, k).round().astype(int).tolist())
    crop_tmp = _fresh_dir(out / "crop511" / f".{video.name}.partial") if (opts.crops and trajs) else None
    if crop_tmp is not None:
        for t in trajs:
            (crop_tmp / f"{t.track_id:02d}").mkdir()
    thumbs, brightened = [], False
    tw = 400
    if crop_tmp is not None or sample:
        for i, _, image in _Frames(video):
            if crop_tmp is not None:
                for tid, b in by_frame.get(i, []):
                    _imwrite(crop_tmp / f"{tid:02d}" / f"{i:06d}.00.x.jpg", _crop(image, b))
            if i in sample:
                thumb, s, bright = _display(image, tw)
                brightened |= bright
                for tid, b in by_frame.get(i, []):
                    from ..tracking.draw import draw_box

                    draw_box(thumb, np.asarray(b) * s, _color(tid), f"{tid:02d}", 1)
                cv2.putText(thumb, f"#{i}", (4, thumb.shape[0] - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                            (255, 255, 255), 1, cv2.LINE_AA)
                thumbs.append((i, thumb))
            if crop_tmp is None and i >= max(sample):
                break
    t_crop = time.perf_counter() - t2

    index = {f"{t.track_id:02d}": {f"{int(f):06d}": [round(float(b[0]), 2), round(float(b[1]), 2),
                                                   round(float(b[0] + b[2]), 2), round(float(b[1] + b[3]), 2)]
                                   for f, b in zip(t.frames, t.boxes)} for t in trajs}
    # outputs in order; the part file last
    atomic_write_text(out / "tracks" / f"{video.name}.txt", mot_lines(trajs))
    if crop_tmp is not None:
        _replace_dir(crop_tmp, out / "crop511" / video.name)
    elif (out / "crop511" / video.name).exists():
        shutil.rmtree(out / "crop511" / video.name)  # a re-run that found nothing this time
    title = f"{video.name}: {len(trajs)} trajectories, prompt {' . '.join(phrases)!r}, {det.name}"
    sheet = _contact_sheet(thumbs, trajs, n_frames, title, phrases, brightened)
    contact = out / "contact" / f"{video.name}.png"
    contact.parent.mkdir(parents=True, exist_ok=True)
    tmp = contact.with_name(f".{contact.stem}.partial.png")
    _imwrite(tmp, sheet)
    os.replace(tmp, contact)
    if det_dir is not None:
        _replace_dir(det_dir, out / "detections" / video.name)
    classes: dict[str, int] = {}
    for t in trajs:
        name = phrases[t.label] if 0 <= t.label < len(phrases) else "unknown"
        classes[name] = classes.get(name, 0) + 1
    lengths = [len(t) for t in trajs]
    part = {
        "video": video.name, "source": str(video.path), "frames": n_frames, "size": list(size),
        "frames_with_detections": with_dets, "detections": n_dets, "trajectories": len(trajs),
        "lengths": lengths, "classes": classes, "empty": not trajs,
        "crops": sum(lengths) if crop_tmp is not None else 0,
        "seconds": {"detect": round(t_det, 3), "associate": round(t_assoc, 3), "postprocess": round(t_post, 3),
                    "crops_and_sheet": round(t_crop, 3)},
        "detector_fps": round(n_frames / t_det, 2) if t_det > 0 else None,
        "association_fps": round(n_frames / t_assoc, 1) if t_assoc > 0 else None,
        "missing_detection_files": getattr(det, "missing", 0) if isinstance(det, PrecomputedDetector) else 0,
        "frame_count_hint": n_hint,
        "index": index,
    }
    if isinstance(det, PrecomputedDetector):
        det.missing = 0
    _atomic_json(out / "parts" / f"{video.name}.json", part)
    (out / "failed" / f"{video.name}.json").unlink(missing_ok=True)
    return part


# ----------------------------------------------------------------------------- many videos


def _record_failure(out: Path, video: VideoInput, exc: BaseException) -> dict:
    msg = str(exc) if isinstance(exc, TdaError) else f"{type(exc).__name__}: {exc}"
    info = {"video": video.name, "source": str(video.path), "error": msg,
            "traceback": None if isinstance(exc, TdaError) else traceback.format_exc()}
    _atomic_json(out / "failed" / f"{video.name}.json", info)
    for tmp in (out / "crop511" / f".{video.name}.partial", out / "detections" / f".{video.name}.partial"):
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return info


def _worker(job):
    """Process-pool entry: mine one video, never raise (the error is recorded)."""
    video, opts_dict, out = job
    import cv2

    cv2.setNumThreads(1)
    opts = MineOptions(**opts_dict)
    try:
        part = mine_video(video, opts, Path(out))
        return "ok", video.name, {k: v for k, v in part.items() if k != "index"}
    except Exception as exc:  # noqa: BLE001 - one video's crash must not stop the others
        return "failed", video.name, _record_failure(Path(out), video, exc)


def _count(video: VideoInput) -> int:
    try:
        return len(_Frames(video))
    except TdaError:
        return 0  # reported when the video itself is mined


@dataclass
class MineResult:
    done: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)
    merged: bool = False


def _check_options(out: Path, opts: MineOptions, overwrite: bool) -> None:
    path = out / "mine.json"
    fp = opts.fingerprint()
    if path.is_file() and not overwrite:
        try:
            old = json.loads(path.read_text()).get("options")
        except ValueError:
            old = None
        if old != fp:
            diff = sorted(k for k in set(fp) | set(old or {}) if (old or {}).get(k) != fp.get(k))
            raise TdaError(f"{out} was mined with other options ({', '.join(diff)}); use another --out, "
                           "the same options, or --overwrite")
    if overwrite:
        for name in ("tracks", "crop511", "contact", "detections", "parts", "failed", "shards"):
            if (out / name).is_dir():
                shutil.rmtree(out / name)
        for name in ("train.json", "report.json", "report.md"):
            (out / name).unlink(missing_ok=True)
    from .. import __version__

    _atomic_json(path, {"options": fp, "tdatrack_version": __version__})


def mine(videos: list[VideoInput], out: str | Path, opts: MineOptions, shard: tuple[int, int] | None = None,
         workers: int = 1, overwrite: bool = False, progress: bool = True, log=print) -> MineResult:
    """Mine ``videos`` (this shard's share) into ``out``; resumable: finished videos are kept."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise TdaError(f"--out {out} exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    _check_options(out, opts, overwrite)
    mine_list = shard_videos(videos, shard)
    res = MineResult()
    todo = []
    for v in mine_list:
        if (out / "parts" / f"{v.name}.json").is_file():
            res.skipped.append(v.name)
        else:
            todo.append(v)
    if res.skipped:
        log(f"resuming: {len(res.skipped)} video(s) already mined, {len(todo)} to go")
    if todo:
        from tqdm import tqdm

        from .prompts import PRESET_PROMPT, parse_prompt

        parse_prompt(PRESET_PROMPT if opts.prompt is None else opts.prompt)  # a bad prompt fails once, here
        if workers <= 1:
            _detector(opts)  # so does a bad model
            counts = [_count(v) for v in todo]
            bar = tqdm(total=sum(counts) or None, unit="frame", disable=None if progress else True, dynamic_ncols=True)
            for v in todo:
                bar.set_postfix_str(v.name)
                try:
                    mine_video(v, opts, out, on_frame=lambda: bar.update(1))
                    res.done.append(v.name)
                except KeyboardInterrupt:
                    raise
                except Exception as exc:  # noqa: BLE001
                    info = _record_failure(out, v, exc)
                    res.failed[v.name] = info["error"]
                    bar.write(f"video {v.name} failed: {info['error']}")
            bar.close()
        else:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            jobs = [(v, asdict(opts), str(out)) for v in todo]
            bar = tqdm(total=len(jobs), unit="video", disable=None if progress else True, dynamic_ncols=True)
            with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=mp.get_context("spawn")) as pool:
                for status, name, info in pool.map(_worker, jobs):
                    if status == "ok":
                        res.done.append(name)
                    else:
                        res.failed[name] = info["error"]
                        bar.write(f"video {name} failed: {info['error']}")
                    bar.update(1)
            bar.close()
    if shard is None:
        finalize(out, [v.name for v in videos])
        res.merged = True
    else:
        k, n = shard
        _atomic_json(out / "shards" / f"{k}-of-{n}.json",
                     {"shard": k, "of": n, "videos": [v.name for v in mine_list], "failed": sorted(res.failed)})
        present = [out / "shards" / f"{i}-of-{n}.json" for i in range(n)]
        if all(p.is_file() for p in present):  # the last shard to finish merges
            names = sorted({v for p in present for v in json.loads(p.read_text())["videos"]})
            finalize(out, names)
            res.merged = True
    return res


def finalize(out: str | Path, videos: list[str] | None = None) -> dict:
    """Merge the per-video parts into train.json and the report (``tdatrack mine --merge``).

    ``videos``: the names expected (None: every part present). Missing or failed videos are
    listed in the report. train.json holds only videos with trajectories (the training
    loader drops empty ones anyway).
    """
    out = Path(out)
    parts_dir = out / "parts"
    if videos is None:
        names = sorted(p.stem for p in parts_dir.glob("*.json")) if parts_dir.is_dir() else []
        names += sorted(p.stem for p in (out / "failed").glob("*.json")) if (out / "failed").is_dir() else []
        names = sorted(set(names))
        if not names:
            raise TdaError(f"nothing to merge in {out}: no parts/*.json (run tdatrack mine first)")
    else:
        names = list(videos)
    index, parts, failed, missing = {}, [], {}, []
    for name in names:
        p = parts_dir / f"{name}.json"
        if p.is_file():
            part = json.loads(p.read_text())
            parts.append(part)
            if part["index"]:
                index[name] = part["index"]
        elif (out / "failed" / f"{name}.json").is_file():
            failed[name] = json.loads((out / "failed" / f"{name}.json").read_text())["error"]
        else:
            missing.append(name)
    shards = sorted((out / "shards").glob("*-of-*.json")) if (out / "shards").is_dir() else []
    missing_shards = []
    if shards:
        n = json.loads(shards[0].read_text())["of"]
        missing_shards = [i for i in range(n) if not (out / "shards" / f"{i}-of-{n}.json").is_file()]
    _atomic_json(out / "train.json", index)
    report = _report(parts, failed, missing, missing_shards)
    _atomic_json(out / "report.json", report)
    atomic_write_text(out / "report.md", _report_md(report))  # last
    return report


def _report(parts, failed, missing, missing_shards) -> dict:
    lengths = [n for p in parts for n in p["lengths"]]
    classes: dict[str, int] = {}
    for p in parts:
        for k, v in p["classes"].items():
            classes[k] = classes.get(k, 0) + v
    det_t = sum(p["seconds"]["detect"] for p in parts)
    frames = sum(p["frames"] for p in parts)
    per_video = [{k: p[k] for k in ("video", "frames", "frames_with_detections", "detections", "trajectories",
                                    "classes", "empty", "crops", "detector_fps", "association_fps")}
                 | {"median_length": float(np.median(p["lengths"])) if p["lengths"] else 0}
                 for p in parts]
    hist_edges = [1, 10, 25, 50, 100, 250, 500, 1000, 10 ** 9]
    hist = {f"{a}-{b - 1}" if b < 10 ** 9 else f"{a}+": int(sum(a <= n < b for n in lengths))
            for a, b in zip(hist_edges[:-1], hist_edges[1:])}
    return {
        "videos": len(parts), "frames": frames, "trajectories": len(lengths), "crops": sum(p["crops"] for p in parts),
        "frames_with_detections": sum(p["frames_with_detections"] for p in parts),
        "objects_per_class": classes, "length_histogram": hist,
        "median_length": float(np.median(lengths)) if lengths else 0,
        "empty_videos": [p["video"] for p in parts if p["empty"]],
        "failed_videos": failed, "missing_videos": missing, "missing_shards": missing_shards,
        "detector_fps": round(frames / det_t, 2) if det_t > 0 else None,
        "per_video": per_video,
    }


def _report_md(r: dict) -> str:
    lines = ["# Mining report", "",
             f"{r['videos']} videos, {r['frames']} frames ({r['frames_with_detections']} with detections), "
             f"{r['trajectories']} trajectories, {r['crops']} crops; median trajectory length "
             f"{r['median_length']:.0f} frames; detector {r['detector_fps'] or '-'} frames/s.", "",
             "Objects (trajectories) per class: " + (", ".join(f"{k} {v}" for k, v in
                                                          sorted(r["objects_per_class"].items())) or "none"),
             "", "Trajectory lengths: " + ", ".join(f"{k}: {v}" for k, v in r["length_histogram"].items() if v), ""]
    if r["empty_videos"]:
        lines += [f"**Nothing found** (no trajectory, no crops) in: {', '.join(r['empty_videos'])}", ""]
    if r["failed_videos"]:
        lines += ["**Failed videos** (the others are complete; fix and run again to resume):", ""]
        lines += [f"- {k}: {v}" for k, v in sorted(r["failed_videos"].items())] + [""]
    if r["missing_videos"]:
        lines += [f"**Not mined yet:** {', '.join(r['missing_videos'])}", ""]
    if r["missing_shards"]:
        lines += [f"**Shards not finished:** {', '.join(map(str, r['missing_shards']))}", ""]
    lines += ["| video | frames | with detections | trajectories | median length | classes | contact sheet |",
              "|---|---|---|---|---|---|---|"]
    for p in r["per_video"]:
        cls = ", ".join(f"{k} {v}" for k, v in sorted(p["classes"].items())) or "—"
        lines.append(f"| {p['video']} | {p['frames']} | {p['frames_with_detections']} | {p['trajectories']} | "
                     f"{p['median_length']:.0f} | {cls} | [png](contact/{p['video']}.png) |")
    return "\n".join(lines) + "\n"
