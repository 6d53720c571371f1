"""`tdatrack track`: follow one object through a video, a frame folder or a camera."""

from __future__ import annotations

import time
from pathlib import Path

from ..errors import TdaError
from .common import add_device, parse_box, parse_sets


def register(sub) -> None:
    p = sub.add_parser("track", help="track one object in a video, frame folder or camera",
                       description="Track one object. The first frame's box comes from --init "
                                   "(or is drawn with the mouse when --show is given without --init).")
    p.add_argument("--checkpoint", default=None, help="checkpoint path or shipped model name (default: tda-tiny)")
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
                   help="override a tracking hyper-parameter, e.g. --set penalty_k=0.06 (repeatable)")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: all cores)")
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


def run(args) -> int:
    import torch
    from tqdm import tqdm

    from ..data.video import FrameSource
    from ..models.checkpoint import atomic_write
    from ..tracking.draw import VideoSink, draw_box, draw_text
    from ..tracking.tracker import Tracker

    if args.init is None and not args.show:
        raise TdaError("give --init x,y,w,h (or --show to draw the box)")
    init = parse_box(args.init) if args.init else None
    if args.max_frames is not None and args.max_frames < 1:
        raise TdaError("--max-frames must be at least 1")
    if args.threads:
        torch.set_num_threads(args.threads)
    source = FrameSource(video=args.video, frames=args.frames, camera=args.camera)
    tracker = Tracker.from_checkpoint(args.checkpoint, device=args.device, exact=args.exact, **parse_sets(args.set))

    boxes: list[tuple[float, ...]] = []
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
                canvas = draw_box(frame.copy(), box, label=f"{score:.2f}")
                if times:
                    draw_text(canvas, f"#{i + 1}  {1.0 / max(times[-1], 1e-9):.1f} FPS")
                if args.save_video:
                    if sink is None:
                        sink = VideoSink(args.save_video, source.fps, (frame.shape[1], frame.shape[0]))
                    sink.write(canvas)
                if args.show:
                    import cv2

                    try:
                        cv2.imshow("tdatrack", canvas)
                        if cv2.waitKey(1) & 0xFF in (27, ord("q")):
                            break
                    except cv2.error:
                        raise TdaError("--show needs an OpenCV build with GUI support") from None
            bar.update(1)
        ok = True
    finally:
        bar.close()
        source.close()
        if sink is not None:
            sink.close(keep=True)
        # what was tracked is kept even when the run stops early
        if args.out and boxes:
            lines = "".join(",".join(f"{v:.4f}" for v in b) + "\n" for b in boxes)
            atomic_write(Path(args.out), lambda tmp: Path(tmp).write_text(lines))
    if not ok:
        return 1
    fps = len(times) / sum(times) if times else 0.0
    print(f"tracked {len(boxes)} frames of {source.name} at {fps:.1f} FPS"
          + (f"; boxes: {args.out}" if args.out else "") + (f"; video: {args.save_video}" if args.save_video else ""))
    return 0
