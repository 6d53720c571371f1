"""What a mining run writes: training crops, the train.json index, contact sheets, per-video
parts and failures, and the merged report (the layout is described in ``mine``)."""

from __future__ import annotations

import colorsys
import json
import shutil
import traceback
from pathlib import Path

import cv2
import numpy as np

from ..data.crop import context_size, get_subwindow
from ..errors import TdaError
from ..fileio import atomic_write_bytes, atomic_write_text, replace_dir
from ..tracking.draw import draw_box
from .discovery import VideoFrames, VideoInput
from .offline import trusted
from .trajectories import Trajectory

CROP_SIZE, EXEMPLAR, CONTEXT = 511, 127, 0.5
THUMB_WIDTH = 400


# ----------------------------------------------------------------------------- file helpers


def write_json(path: Path, data) -> None:
    atomic_write_text(path, json.dumps(data, indent=1, sort_keys=True) + "\n")


def fresh_dir(path: Path) -> Path:
    if path.exists():
        shutil.rmtree(path)
    path.mkdir(parents=True)
    return path


def encode_image(suffix: str, image, params=()) -> bytes:
    ok, buf = cv2.imencode(suffix, image, list(params))
    if not ok:  # pragma: no cover
        raise TdaError(f"cannot encode an image as {suffix}")
    return buf.tobytes()


# ----------------------------------------------------------------------------- crops and thumbnails


def search_crop(image, box):
    """The 511 search crop around an x, y, w, h box: side s_z·511/127, the frame's mean as padding."""
    x, y, w, h = (float(v) for v in box)
    s_x = context_size(w, h, CONTEXT) * CROP_SIZE / EXEMPLAR
    pad = np.array(cv2.mean(image)[:3])
    return get_subwindow(image, (x + w / 2, y + h / 2), CROP_SIZE, max(1, round(s_x)), pad)


def display_thumbnail(image, width: int):
    """A thumbnail; dark (night) frames are brightened with a gamma for a person to see them."""
    h, w = image.shape[:2]
    thumb = cv2.resize(image, (width, max(1, round(h * width / w))), interpolation=cv2.INTER_AREA)
    mean = float(thumb.mean())
    if mean < 70:
        gamma = np.log(110 / 255) / np.log(max(mean, 1.0) / 255)
        lut = np.clip(((np.arange(256) / 255.0) ** gamma) * 255, 0, 255).astype(np.uint8)
        thumb = cv2.LUT(thumb, lut)
    return thumb, width / w, mean < 70


def training_frames(t: Trajectory) -> np.ndarray:
    """Which of a trajectory's frames go into the training index and crops: all of them, or, for
    one with a per-frame provenance (``source``: the offline association), the trusted ones
    (``offline.trusted``: detected, or tracked with the two passes agreeing)."""
    src = getattr(t, "source", None)
    return np.ones(len(t.frames), bool) if src is None else trusted(src)


def track_color(track_id: int) -> tuple[int, int, int]:
    r, g, b = colorsys.hsv_to_rgb((track_id * 0.618034) % 1.0, 0.85, 1.0)
    return int(b * 255), int(g * 255), int(r * 255)


def crops_and_thumbnails(video: VideoInput, trajs: list[Trajectory], n_frames: int, out: Path, crops: bool,
                         contact_frames: int) -> tuple[Path | None, list, bool]:
    """The second pass over a video: every trajectory box's search crop, written to a partial
    folder (None when there is nothing to crop), and the contact sheet's thumbnails of
    ``contact_frames`` evenly spaced frames with the boxes drawn; whether they were brightened."""
    by_frame: dict[int, list] = {}  # (id, box, cropped) of each trajectory through each frame
    for t in trajs:
        for f, b, keep in zip(t.frames, t.boxes, training_frames(t)):
            by_frame.setdefault(int(f), []).append((t.track_id, b, bool(keep)))
    k = max(1, min(contact_frames, n_frames))
    sample = set(np.linspace(0, n_frames - 1, k).round().astype(int).tolist())
    crop_tmp = fresh_dir(out / "crop511" / f".{video.name}.partial") if (crops and trajs) else None
    if crop_tmp is not None:
        for t in trajs:
            (crop_tmp / f"{t.track_id:02d}").mkdir()
    thumbs, brightened = [], False
    if crop_tmp is not None or sample:
        for i, _, image in VideoFrames(video):
            if crop_tmp is not None:
                for tid, b, keep in by_frame.get(i, []):
                    if not keep:
                        continue
                    path = crop_tmp / f"{tid:02d}" / f"{i:06d}.00.x.jpg"
                    path.write_bytes(encode_image(path.suffix, search_crop(image, b)))
            if i in sample:
                thumb, s, bright = display_thumbnail(image, THUMB_WIDTH)
                brightened |= bright
                for tid, b, _ in by_frame.get(i, []):
                    draw_box(thumb, np.asarray(b) * s, track_color(tid), f"{tid:02d}", 1)
                cv2.putText(thumb, f"#{i}", (4, thumb.shape[0] - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                            (255, 255, 255), 1, cv2.LINE_AA)
                thumbs.append((i, thumb))
            if crop_tmp is None and i >= max(sample):
                break
    return crop_tmp, thumbs, brightened


def place_crops(out: Path, video: str, crop_tmp: Path | None) -> None:
    """The finished crop folder into place; without one, a former run's crops are removed."""
    if crop_tmp is not None:
        replace_dir(crop_tmp, out / "crop511" / video)
    elif (out / "crop511" / video).exists():
        shutil.rmtree(out / "crop511" / video)  # a re-run that found nothing this time


# ----------------------------------------------------------------------------- contact sheet


def contact_sheet(thumbs, trajs, n_frames, title, phrases, brightened) -> np.ndarray:
    """Thumbnails in a grid (4 wide), then a timeline: one row per trajectory, solid where a
    detection was matched, thin where interpolated."""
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
        col = track_color(t.track_id)
        name = phrases[t.label] if 0 <= t.label < len(phrases) else "?"
        cv2.putText(sheet, f"{t.track_id:02d} {name}"[:14], (8, y + 9), cv2.FONT_HERSHEY_SIMPLEX, 0.38, col, 1,
                    cv2.LINE_AA)
        xs = left + (np.asarray(t.frames) / span * (right - left)).astype(int)
        for x, obs in zip(xs, t.observed):
            cv2.line(sheet, (int(x), y + (1 if obs else 4)), (int(x), y + (9 if obs else 6)), col, 1)
    return sheet


def write_contact_sheet(path: Path, sheet: np.ndarray) -> None:
    atomic_write_bytes(path, encode_image(path.suffix, sheet))


# ----------------------------------------------------------------------------- index, parts, failures


def track_index(trajs: list[Trajectory]) -> dict:
    """train.json's entry of one video: track id "%02d" → frame "%06d" → [x1, y1, x2, y2] (0.01 px);
    the frames of :func:`training_frames`."""
    return {f"{t.track_id:02d}": {f"{int(f):06d}": [round(float(b[0]), 2), round(float(b[1]), 2),
                                                  round(float(b[0] + b[2]), 2), round(float(b[1] + b[3]), 2)]
                                  for f, b, keep in zip(t.frames, t.boxes, training_frames(t)) if keep}
            for t in trajs}


def record_failure(out: Path, video: VideoInput, exc: BaseException) -> dict:
    """failed/<video>.json with the error (and the traceback of an unexpected one); the video's
    partial folders are removed."""
    msg = str(exc) if isinstance(exc, TdaError) else f"{type(exc).__name__}: {exc}"
    info = {"video": video.name, "source": str(video.path), "error": msg,
            "traceback": None if isinstance(exc, TdaError) else traceback.format_exc()}
    write_json(out / "failed" / f"{video.name}.json", info)
    for tmp in (out / "crop511" / f".{video.name}.partial", out / "detections" / f".{video.name}.partial"):
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return info


# ----------------------------------------------------------------------------- merged index and report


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
    write_json(out / "train.json", index)
    report = _report(parts, failed, missing, missing_shards)
    write_json(out / "report.json", report)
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
    report = {
        "videos": len(parts), "frames": frames, "trajectories": len(lengths), "crops": sum(p["crops"] for p in parts),
        "frames_with_detections": sum(p["frames_with_detections"] for p in parts),
        "objects_per_class": classes, "length_histogram": hist,
        "median_length": float(np.median(lengths)) if lengths else 0,
        "empty_videos": [p["video"] for p in parts if p["empty"]],
        "failed_videos": failed, "missing_videos": missing, "missing_shards": missing_shards,
        "detector_fps": round(frames / det_t, 2) if det_t > 0 else None,
        "per_video": per_video,
    }
    with_sources = [p for p in parts if "frames_by_source" in p]
    if with_sources:  # the offline association: trajectory frames by provenance, and the trusted ones
        by_source: dict[str, int] = {}
        for p in with_sources:
            for k, v in p["frames_by_source"].items():
                by_source[k] = by_source.get(k, 0) + v
        report["frames_by_source"] = by_source
        report["trusted_frames"] = sum(p["trusted_frames"] for p in with_sources)
    return report


def _report_md(r: dict) -> str:
    lines = ["# Mining report", "",
             f"{r['videos']} videos, {r['frames']} frames ({r['frames_with_detections']} with detections), "
             f"{r['trajectories']} trajectories, {r['crops']} crops; median trajectory length "
             f"{r['median_length']:.0f} frames; detector {r['detector_fps'] or '-'} frames/s.", "",
             "Objects (trajectories) per class: " + (", ".join(f"{k} {v}" for k, v in
                                                          sorted(r["objects_per_class"].items())) or "none"),
             "", "Trajectory lengths: " + ", ".join(f"{k}: {v}" for k, v in r["length_histogram"].items() if v), ""]
    if "frames_by_source" in r:
        lines += ["Trajectory frames by provenance: " + ", ".join(f"{k} {v}" for k, v in r["frames_by_source"].items())
                  + f"; the training index and crops hold the {r['trusted_frames']} trusted ones (detected, or "
                    "tracked with the forward and backward passes agreeing).", ""]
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


__all__ = ["CONTEXT", "CROP_SIZE", "EXEMPLAR", "contact_sheet", "crops_and_thumbnails", "display_thumbnail",
           "encode_image", "finalize", "fresh_dir", "place_crops", "record_failure", "search_crop", "track_color",
           "track_index", "training_frames", "write_contact_sheet", "write_json"]
