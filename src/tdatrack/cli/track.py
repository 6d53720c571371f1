"""`tdatrack track`: follow one object through a video, a frame folder or a camera."""

from __future__ import annotations

import time
from pathlib import Path

from ..errors import TdaError
from .common import add_backend, add_device, check_backend, parse_box, parse_sets


def register(sub) -> None:
    p = sub.add_parser("track", help="track one object in a video, frame folder or camera",
                       description="Track one object. The first frame's box comes from --init "
                                   "(or is drawn with the mouse when --show is given without --init).")
    p.add_argument("--checkpoint", default=None, help="checkpoint path or shipped model name (default: tda-nano)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--video", help="video file")
    src.add_argument("--frames", help="folder of frames (sorted by name)")
    src.add_argument("--camera", type=int, help="camera index")
    p.add_argument("--init", help="first-frame box x,y,w,h (0-based pixels)")
    p.add_argument("--out", help="write one x,y,w,h line per frame (line 1: the init box)")
    p.add_argument("--save-video", help="write the frames with box and score drawn (.mp4 or .avi)")
    p.add_argument("--show", action="store_true", help="show the frames in a window")
    p.add_argument("--max-frames", type=int, default=None, help="stop after this many frames")
    p.add_argument("--exact", action="store_true",
                   help="the official floating-point op order (bit-identical to the official tracker, slower)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a tracking setting, e.g. --set search.penalty_k=0.06 (repeatable; "
                        "`tdatrack info CHECKPOINT` lists them)")
    p.add_argument("--threads", type=int, default=None, help="CPU threads (default: all cores)")
    p.add_argument("--realtime", action="store_true",
                   help="streaming: always track the newest frame and drop stale ones (a video or frame folder "
                        "plays at its frame rate, like a camera); shows the latency. Always on with --camera")
    p.add_argument("--fps", type=float, default=None,
                   help="with --realtime: play a video/frame folder at this rate (default: the file's rate, 30 for folders)")
    add_backend(p)
    add_device(p)
    p.set_defaults(func=run)


def _select_roi(frame):
    import cv2

    try:
        x, y, w, h = cv2.selectROI("tdatrack: draw the target, then ENTER", frame, False, False)
        cv2.destroyAllWindows()
    except cv2.error:
        raise TdaError("--show without --init needs an OpenCV build with GUI support; pass --init x,y,w,h") from None
    if w <= 0 or h <= 0:
        raise TdaError("no box was drawn")
    return float(x), float(y), float(w), float(h)


def build_tracker(args):
    """The tracker the back-end options ask for."""
    from ..tracking.factory import tracker_from_checkpoint
    from ..tracking.tracker import Tracker

    check_backend(args)
    overrides = parse_sets(args.set)
    if args.backend == "onnx":
        return Tracker.from_onnx(args.onnx, precision=args.precision or "fp32", provider=args.provider,
                                 threads=args.threads, **overrides)
    return tracker_from_checkpoint(args.checkpoint, device=args.device, exact=args.exact,
                                   precision=args.precision or "fp32", **overrides)


def run(args) -> int:
    import torch
    from tqdm import tqdm

    from ..data.video import FrameSource
    from ..models.checkpoint import atomic_write
    from ..tracking.draw import VideoSink, draw_text, draw_tracked

    if args.init is None and not args.show:
        raise TdaError("give --init x,y,w,h (or --show to draw the box)")
    init = parse_box(args.init) if args.init else None
    if args.max_frames is not None and args.max_frames < 1:
        raise TdaError("--max-frames must be at least 1")
    if args.fps is not None and (not args.realtime or args.camera is not None):
        raise TdaError("--fps paces a video or frame folder in --realtime mode")
    if args.fps is not None and not args.fps > 0:
        raise TdaError(f"--fps must be positive, got {args.fps:g}")
    if args.threads is not None and args.threads < 1:
        raise TdaError("--threads must be at least 1")
    if args.threads:
        torch.set_num_threads(args.threads)
    source = FrameSource(video=args.video, frames=args.frames, camera=args.camera)
    try:
        tracker = build_tracker(args)
    except BaseException:
        source.close()
        raise
    if args.realtime or args.camera is not None:
        return _run_realtime(args, source, tracker, init)

    boxes: list[tuple[float, ...]] = []
    lost_score = _lost_score(tracker)
    sink = None
    total = len(source) or None
    if args.max_frames:
        total = min(total or args.max_frames, args.max_frames)
    bar = tqdm(total=total, unit="frame", disable=None, desc=source.name, leave=False)
    times = []
    ok = False
    try:
        for i, frame in enumerate(source):
            if args.max_frames and i >= args.max_frames:
                break
            if i == 0:
                if init is None:
                    init = _select_roi(frame)
                tracker.init(frame, init)
                box, score = init, 1.0
            else:
                t0 = time.perf_counter()
                box, score = tracker.track(frame)
                times.append(time.perf_counter() - t0)
            boxes.append(tuple(box))
            if args.save_video or args.show:
                canvas = draw_tracked(frame, box, score, lost_score)
                if times:
                    draw_text(canvas, f"#{i + 1}  {1.0 / max(times[-1], 1e-9):.1f} FPS")
                if args.save_video:
                    if sink is None:
                        sink = VideoSink(args.save_video, source.fps, (frame.shape[1], frame.shape[0]))
                    sink.write(canvas)
                if args.show and _show(canvas):
                    break
            bar.update(1)
        ok = True
    finally:
        bar.close()
        source.close()
        if sink is not None:
            sink.close(keep=True)
        # what was tracked is kept even when the run stops early
        if args.out and boxes:
            _write_boxes(args.out, boxes, atomic_write)
    if not ok:
        return 1
    fps = len(times) / sum(times) if times else 0.0
    print(f"tracked {len(boxes)} frames of {source.name} at {fps:.1f} FPS"
          + (f"; boxes: {args.out}" if args.out else "") + (f"; video: {args.save_video}" if args.save_video else ""))
    return 0


def _show(canvas) -> bool:
    """Show a frame; True when the user asked to stop (Esc or q)."""
    import cv2

    try:
        cv2.imshow("tdatrack", canvas)
        return cv2.waitKey(1) & 0xFF in (27, ord("q"))
    except cv2.error:
        raise TdaError("--show needs an OpenCV build with GUI support") from None


def _write_boxes(path, boxes, atomic_write) -> None:
    lines = "".join(",".join(f"{v:.4f}" for v in b) + "\n" for b in boxes)
    atomic_write(Path(path), lambda tmp: Path(tmp).write_text(lines))


def _run_realtime(args, source, tracker, init) -> int:
    """Streaming loop: newest frame first, stale frames dropped, latency shown.

    ``--out`` gets one line per source frame: the latest box that had been computed
    when that frame arrived (the latency-aware trajectory, as ``test --realtime``)."""
    import numpy as np

    from ..evaluation.realtime import pair_latest
    from ..models.checkpoint import atomic_write
    from ..tracking.draw import VideoSink, draw_text, draw_tracked
    from ..tracking.stream import LatestFrameReader

    pace = None if args.camera is not None else (args.fps or source.fps or 30.0)
    reader = LatestFrameReader(source, fps=pace)
    done_at: list[float] = []  # completion time of each result
    results: list[tuple[float, ...]] = []
    lost_score = _lost_score(tracker)
    latencies: list[float] = []
    sink = None
    ok = False
    try:
        while True:
            item = reader.get()
            if item is None:
                break
            if args.max_frames and item.index >= args.max_frames:
                break
            frame = item.image
            if not results:
                box = init if init is not None else _select_roi(frame)
                init = box
                tracker.init(frame, box)
                score = 1.0
            else:
                box, score = tracker.track(frame)
            now = time.perf_counter()
            latency = now - item.arrival
            results.append(tuple(box))
            done_at.append(now if len(results) > 1 else reader.start_time or now)
            if len(results) > 1:
                latencies.append(latency)
            if args.save_video or args.show:
                canvas = draw_tracked(frame, box, score, lost_score)
                draw_text(canvas, f"#{item.index + 1}  latency {1000 * latency:.0f} ms  dropped {reader.dropped}")
                if args.save_video:
                    if sink is None:
                        sink = VideoSink(args.save_video, pace or 30.0, (frame.shape[1], frame.shape[0]))
                    sink.write(canvas)
                if args.show and _show(canvas):
                    break
        ok = True
    finally:
        reader.close()
        source.close()
        if sink is not None:
            sink.close(keep=True)
        if args.out and results:
            arrivals = reader.arrivals[: (args.max_frames or len(reader.arrivals))]
            idx = pair_latest(done_at, len(arrivals), arrivals=arrivals)
            _write_boxes(args.out, [results[i] for i in idx], atomic_write)
    if not ok:
        return 1
    lat = np.asarray(latencies) * 1000
    stats = (f"latency median {np.median(lat):.0f} ms, p95 {np.percentile(lat, 95):.0f} ms; "
             if len(lat) else "")
    print(f"streamed {source.name}: {len(results)} frames tracked, {reader.dropped} dropped; {stats}"
          + (f"boxes: {args.out}" if args.out else "").rstrip("; "))
    return 0


def _lost_score(tracker) -> float:
    """The score under which the box is drawn as lost (0: never, for trackers without one)."""
    return getattr(getattr(tracker, "config", None), "lost_score", 0.0)
