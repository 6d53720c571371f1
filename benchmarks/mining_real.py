"""Offline mining of the real footage in $TDATRACK_SHARED/data with the offline YOLOX-Nano detector.

No ground truth ships with these, so this reports what was mined, not how well:

* ``night/person11`` (261 frames, 1920x1080, a real night UAV sequence; a test sequence, so
  nothing here was chosen on it), prompt ``person``;
* ``video/birds.mp4`` (60 frames, 1080p, flying cranes), prompt ``bird``;
* ``night/darktrack2021-first-frames`` (48 first frames of real night UAV sequences): stills,
  so detections only (the paper's preset prompt), no association.

The videos are mined with ``tdatrack mine --association offline`` (the library's
``tdatrack.mining.mine``, so a video that fails is reported and the others go on), YOLOX-Nano
on the whole frame and a 2x2 grid of tiles at a 0.01 score floor (the offline association
decides per track, not per detection, so it sees every box). Per video it records the
trajectories, the frames any trajectory covers, each frame's provenance (detected, tracked
by the gap filler, interpolated, extrapolated), the trusted frames (the training rule) and the
time of each stage; it writes a contact sheet per video and, for person11, the trajectory with the most
trusted frames, frame by frame (every 10th frame, the box coloured by its provenance) as small
JPEGs under ``--img`` (WORK/img: not in the repository, as the footage is not for
redistribution), and the same frames' boxes and provenance in the result file.

    python benchmarks/mining_real.py [--frames N] [--work /tmp/tdatrack-mining-real]
    python benchmarks/figures.py      # renders benchmarks/results/mining_real.json into docs/mining.md
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from itertools import islice
from pathlib import Path

import cv2
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))

from tdatrack.data.video import list_images  # noqa: E402
from tdatrack.evaluation.speed import cpu_model  # noqa: E402
from tdatrack.mining.discovery import VideoFrames, VideoInput  # noqa: E402
from tdatrack.mining.mine import MineOptions, mine  # noqa: E402
from tdatrack.mining.offline import SOURCE_LETTERS, SOURCES  # noqa: E402
from tdatrack.mining.pipeline import detector_for  # noqa: E402
from tdatrack.mining.prompts import PRESET_PROMPT  # noqa: E402
from tdatrack.mining.trajectories import read_mot  # noqa: E402
from tdatrack.provenance import write_result  # noqa: E402

# provenance letter (offline.SOURCE_LETTERS) -> BGR colour of the frame-by-frame sheet
COLOURS = {"d": (80, 220, 80), "t": (0, 220, 255), "i": (0, 140, 255), "e": (60, 60, 255)}
NAMES = dict(zip(SOURCE_LETTERS, SOURCES))  # letter -> provenance name


def brighten(image: np.ndarray) -> np.ndarray:
    """For display only: a dark frame stretched to its 99.5th percentile, then a gamma."""
    hi = max(float(np.percentile(image, 99.5)), 1.0)
    x = np.clip(image.astype(np.float32) / hi, 0, 1) ** 0.6
    return (x * 255).astype(np.uint8)


def save_jpeg(path: Path, image: np.ndarray, max_width: int = 1100, quality: int = 70) -> int:
    """A small JPEG (the docs' images stay under 300 KB); returns its bytes."""
    h, w = image.shape[:2]
    if w > max_width:
        image = cv2.resize(image, (max_width, round(h * max_width / w)), interpolation=cv2.INTER_AREA)
    path.parent.mkdir(parents=True, exist_ok=True)
    q = quality
    while True:
        ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, q])
        if not ok:
            raise RuntimeError(f"cannot encode {path}")
        if len(buf) < 290_000 or q <= 30:
            break
        q -= 10
    path.write_bytes(buf.tobytes())
    return len(buf)


def picked_frames(video: VideoInput, limit: int | None, step: int) -> tuple[dict[int, np.ndarray], int]:
    """Every ``step``-th frame of the video's first ``limit`` (all: None), by 0-based index, and
    how many frames there were (only the picked ones are held: 1080p frames are 6 MB each)."""
    picked, n = {}, 0
    for i, _, image in islice(VideoFrames(video), limit):
        if i % step == 0:
            picked[i] = image
        n += 1
    return picked, n


def limited(video: VideoInput, limit: int | None, work: Path) -> VideoInput:
    """The video itself, or its first ``limit`` frames as a frame folder (a smoke run)."""
    if not limit:
        return video
    folder = work / "frames" / video.name
    if not folder.is_dir() or len(list(folder.glob("*.jpg"))) != limit:
        folder.mkdir(parents=True, exist_ok=True)
        for i, _, f in islice(VideoFrames(video), limit):
            cv2.imwrite(str(folder / f"{i + 1:06d}.jpg"), f, [cv2.IMWRITE_JPEG_QUALITY, 95])
    return VideoInput(video.name, folder, "frames")


def summarise(part: dict) -> dict:
    """A part file's trajectories: lengths, spans, provenance; the frames covered by any."""
    n = part["frames"]
    covered = np.zeros(n, bool)
    detected = np.zeros(n, bool)
    trajs = []
    for tid, p in sorted(part.get("provenance", {}).items()):
        s = np.array(list(p["sources"]))
        f = p["first"] + np.flatnonzero(s != "-")
        covered[f] = True
        detected[p["first"] + np.flatnonzero(s == "d")] = True
        counts = {NAMES[k]: int((s == k).sum()) for k in NAMES}
        trajs.append({"id": tid, "first": int(f.min()), "last": int(f.max()), "frames": int(len(f)),
                      "trusted": counts["detected"] + counts["tracked"],
                      "confidence": part.get("confidence", {}).get(tid), **counts})
    trajs.sort(key=lambda t: (-t["trusted"], -t["frames"]))  # the most trusted frames first
    return {"frames": n, "size": part["size"], "trajectories": part["trajectories"],
            "frames_covered": int(covered.sum()), "frames_with_a_detected_box": int(detected.sum()),
            "frames_with_detections": part["frames_with_detections"], "detections": part["detections"],
            "frames_by_source": part.get("frames_by_source"), "trusted_frames": part.get("trusted_frames"),
            "seconds": part["seconds"], "detector_fps": part.get("detector_fps"),
            "association_fps": part.get("association_fps"), "gapfill": part.get("gapfill"),
            "best": trajs[:5]}


def read_tracks(path: Path) -> dict[int, dict[int, np.ndarray]]:
    """A MOT file → id → frame (0-based) → xywh."""
    return {i: {f: b for f, b, _ in rows} for i, rows in read_mot(path).items()}


def frame_by_frame(frames: dict[int, np.ndarray], track: dict[int, np.ndarray], sources: dict[int, str],
                   title: str, tile: int = 120, cols: int = 9) -> np.ndarray:
    """The picked frames (:func:`picked_frames`): a crop around the trajectory's box (its last box
    where it has none), brightened, the box coloured by its provenance; the frame number under it."""
    picks = sorted(frames)
    rows = -(-len(picks) // cols)
    sheet = np.full((36 + rows * (tile + 18), cols * (tile + 4) + 4, 3), 30, np.uint8)
    cv2.putText(sheet, title, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (230, 230, 230), 1, cv2.LINE_AA)
    x0 = 6
    for k, name in NAMES.items():
        cv2.rectangle(sheet, (x0, 24), (x0 + 10, 32), COLOURS[k], -1)
        cv2.putText(sheet, name, (x0 + 14, 32), cv2.FONT_HERSHEY_SIMPLEX, 0.36, (220, 220, 220), 1, cv2.LINE_AA)
        x0 += 110
    cv2.putText(sheet, "no box", (x0 + 4, 32), cv2.FONT_HERSHEY_SIMPLEX, 0.36, (150, 150, 150), 1, cv2.LINE_AA)
    known = sorted(track)
    H, W = frames[picks[0]].shape[:2]
    for n, t in enumerate(picks):
        r, c = divmod(n, cols)
        y, x = 36 + r * (tile + 18), 4 + c * (tile + 4)
        box = track.get(t)
        ref = box
        if ref is None and known:  # the nearest frame with a box: where the person was
            ref = track[min(known, key=lambda f: abs(f - t))]
        if ref is None:
            continue
        cx, cy = ref[0] + ref[2] / 2, ref[1] + ref[3] / 2
        side = max(96.0, 2.5 * max(ref[2], ref[3]))
        x1, y1 = int(np.clip(cx - side / 2, 0, W - side)), int(np.clip(cy - side / 2, 0, H - side))
        crop = brighten(frames[t][y1:y1 + int(side), x1:x1 + int(side)])
        scale = tile / crop.shape[1]
        crop = cv2.resize(crop, (tile, tile), interpolation=cv2.INTER_AREA)
        if box is not None:
            col = COLOURS.get(sources.get(t, "d"), (255, 255, 255))
            p1 = (int((box[0] - x1) * scale), int((box[1] - y1) * scale))
            p2 = (int((box[0] + box[2] - x1) * scale), int((box[1] + box[3] - y1) * scale))
            cv2.rectangle(crop, p1, p2, col, 1)
        sheet[y:y + tile, x:x + tile] = crop
        label = f"{t + 1}" + ("" if box is not None else " -")
        cv2.putText(sheet, label, (x + 2, y + tile + 13), cv2.FONT_HERSHEY_SIMPLEX, 0.38,
                    (220, 220, 220) if box is not None else (150, 150, 150), 1, cv2.LINE_AA)
    return sheet


def stills(folder: Path, opts: MineOptions, img: Path, limit: int | None) -> dict:
    """Detections only on each still: count, classes, best score, time; one contact sheet."""
    det = detector_for(opts)
    files = list_images(folder)[:limit]
    rows, thumbs, failed, secs = [], [], {}, 0.0
    for f in files:
        image = cv2.imread(str(f))
        if image is None:
            failed[f.name] = "unreadable image"
            continue
        t0 = time.perf_counter()
        try:
            d = det.detect(image)
        except Exception as exc:  # a still that fails is reported and the others go on
            failed[f.name] = f"{type(exc).__name__}: {exc}"
            continue
        secs += time.perf_counter() - t0
        keep = d.scores >= 0.3
        classes: dict[str, int] = {}
        for lab in d.labels[keep]:
            name = det.phrases[int(lab)] if 0 <= int(lab) < len(det.phrases) else "?"
            classes[name] = classes.get(name, 0) + 1
        rows.append({"still": f.name, "detections": int(len(d)), "at_0.3": int(keep.sum()), "classes_at_0.3": classes,
                     "best_score": round(float(d.scores.max()), 3) if len(d) else None})
        th = brighten(cv2.resize(image, (192, 108), interpolation=cv2.INTER_AREA))
        s = 192 / image.shape[1]
        for b, sc in zip(d.boxes[keep], d.scores[keep]):
            cv2.rectangle(th, (int(b[0] * s), int(b[1] * s)), (int(b[2] * s), int(b[3] * s)), (80, 220, 80), 1)
        cv2.putText(th, f.stem[:22], (2, 104), cv2.FONT_HERSHEY_SIMPLEX, 0.3, (255, 255, 255), 1, cv2.LINE_AA)
        thumbs.append(th)
    cols = 8
    grid = np.full((-(-len(thumbs) // cols) * 110 + 2, cols * 194 + 2, 3), 30, np.uint8)
    for n, th in enumerate(thumbs):
        r, c = divmod(n, cols)
        grid[2 + r * 110:2 + r * 110 + 108, 2 + c * 194:2 + c * 194 + 192] = th
    size = save_jpeg(img / "mining-darktrack-stills.jpg", grid, max_width=1560, quality=65) if thumbs else 0
    return {"stills": len(files), "with_a_detection_at_0.3": sum(r["at_0.3"] > 0 for r in rows),
            "detector_fps": round(len(rows) / secs, 2) if secs else None, "per_still": rows, "failed": failed,
            "sheet": "mining-darktrack-stills.jpg", "sheet_bytes": size}


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--shared", default=os.environ.get("TDATRACK_SHARED", str(HERE.parent.parent / "shared")))
    p.add_argument("--work", default="/tmp/tdatrack-mining-real", help="the mining output folders (scratch)")
    p.add_argument("--out", default=str(HERE / "results" / "mining_real.json"))
    # the contact sheets show the shared footage, which is for testing, not for redistribution:
    # they go beside the work folder, not into the repository
    p.add_argument("--img", default=None, help="where the contact sheets go (default: WORK/img)")
    p.add_argument("--frames", type=int, default=None, help="the first N frames of each video only (smoke run)")
    p.add_argument("--tiles", type=int, default=2)
    p.add_argument("--box-threshold", type=float, default=0.01)
    p.add_argument("--gapfill", default="ncc")
    p.add_argument("--step", type=int, default=10, help="person11's frame-by-frame sheet: every N-th frame")
    args = p.parse_args(argv)
    shared, work = Path(args.shared), Path(args.work)
    img = Path(args.img) if args.img else work / "img"
    img.mkdir(parents=True, exist_ok=True)
    weights = shared / "models" / "yolox-nano" / "yolox_nano.onnx"
    if not weights.is_file():
        print(f"error: {weights} is missing (the offline YOLOX-Nano detector)", file=sys.stderr)
        return 2
    videos = [("person11", VideoInput("person11", shared / "data" / "night" / "person11", "frames"), "person"),
              ("birds", VideoInput("birds", shared / "data" / "video" / "birds.mp4", "file"), "bird")]
    results, t_all = {}, time.time()
    for name, video, prompt in videos:
        if not video.path.exists():
            results[name] = {"error": f"{video.path} is missing"}
            continue
        opts = MineOptions(prompt=prompt, detector="yolox", weights=str(weights), box_threshold=args.box_threshold,
                           tiles=args.tiles, association="offline", gapfill=args.gapfill, crops=False,
                           contact_frames=12)
        v = limited(video, args.frames, work)
        out = work / name
        t0 = time.time()
        res = mine([v], out, opts, overwrite=True, progress=False, log=lambda *a: None)
        wall = time.time() - t0
        if res.failed:
            results[name] = {"error": res.failed[name]}
            print(f"{name}: failed: {res.failed[name]}")
            continue
        part = json.loads((out / "parts" / f"{name}.json").read_text())
        s = summarise(part)
        s.update(prompt=prompt, wall_seconds=round(wall, 1), source=str(video.path.relative_to(shared)))
        sheet = cv2.imread(str(out / "contact" / f"{name}.png"))
        if sheet is not None:
            s["sheet"] = f"mining-{name}.jpg"
            s["sheet_bytes"] = save_jpeg(img / f"mining-{name}.jpg", sheet)
        if name == "person11" and s["best"]:
            best = s["best"][0]
            track = read_tracks(out / "tracks" / f"{name}.txt")[int(best["id"])]
            prov = part["provenance"][best["id"]]
            sources = {prov["first"] + k: ch for k, ch in enumerate(prov["sources"]) if ch != "-"}
            frames, n = picked_frames(v, args.frames, args.step)
            sheet = frame_by_frame(frames, track, sources,
                                   f"person11, trajectory {best['id']} (the most trusted frames), every {args.step}th frame")
            s["frame_by_frame"] = "mining-person11-frames.jpg"
            s["frame_by_frame_bytes"] = save_jpeg(img / "mining-person11-frames.jpg", sheet)
            s["frame_rows"] = [[t + 1, [round(float(x), 1) for x in track[t]] if t in track else None,
                                NAMES.get(sources.get(t, "-"), "no box")] for t in sorted(frames)]
            missing = [t for t in range(n) if t not in sources]
            runs = np.split(np.asarray(missing), np.flatnonzero(np.diff(missing) > 1) + 1) if missing else []
            s["longest_missing_runs"] = [[int(r[0]) + 1, int(r[-1]) + 1] for r in runs if len(r)]
        results[name] = s
        lo = s["best"][0] if s["best"] else None
        print(f"{name}: {s['frames']} frames, {s['trajectories']} trajectories, {s['frames_covered']} frames covered; "
              f"by source {s['frames_by_source']}; longest "
              + (f"{lo['frames']} frames ({lo['first'] + 1}-{lo['last'] + 1}: {lo['detected']} detected, "
                 f"{lo['tracked']} tracked)" if lo else "none") + f"; {wall:.0f} s", flush=True)
    dark = shared / "data" / "night" / "darktrack2021-first-frames"
    if dark.is_dir():
        opts = MineOptions(prompt=PRESET_PROMPT, detector="yolox", weights=str(weights), box_threshold=args.box_threshold,
                           tiles=args.tiles)
        results["darktrack2021-first-frames"] = st = stills(dark, opts, img, args.frames)
        print(f"darktrack2021 first frames: {st['stills']} stills, {st['with_a_detection_at_0.3']} with a detection "
              f"scoring ≥ 0.3; {st['detector_fps']} stills/s", flush=True)
    figures = {"settings": {"detector": "yolox-nano (onnxruntime)", "tiles": args.tiles,
                            "box_threshold": args.box_threshold, "association": "offline", "gapfill": args.gapfill,
                            "frames_limit": args.frames, "machine": f"{cpu_model()}, {os.cpu_count()} cores",
                            "opencv": cv2.__version__},
               "videos": results, "seconds": round(time.time() - t_all)}
    written = write_result(args.out, figures, argv=["python", "benchmarks/mining_real.py", *argv])
    print(f"wrote {written}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
