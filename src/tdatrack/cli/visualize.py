"""`tdatrack visualize`: response maps and class-activation maps of one or two models side by side."""

from __future__ import annotations

from ..errors import TdaError
from .common import add_device, parse_box


def register(sub) -> None:
    p = sub.add_parser("visualize", help="response maps and class-activation maps of one or two models")
    p.add_argument("--checkpoint", action="append", required=True, help="a model (give twice to compare two)")
    p.add_argument("--frames", required=True, help="folder of frames")
    p.add_argument("--init", required=True, help="first-frame box x,y,w,h")
    p.add_argument("--out", required=True, help="output folder for the panels")
    p.add_argument("--max-frames", type=int, default=30)
    # evaluation.visualize.CAM_METHODS, spelt out: importing it here would load torch at start-up
    p.add_argument("--cam", choices=("hirescam", "gradcam"), default="hirescam",
                   help="class-activation map: gradient x feature per position (default) or Grad-CAM")
    add_device(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..data.video import list_images
    from ..evaluation.visualize import visualize
    from ..models.zoo import resolve_checkpoint
    from ..tracking.tracker import resolve_device

    if len(args.checkpoint) > 2:
        raise TdaError("--checkpoint: give one or two models")
    frames = list_images(args.frames)[: max(2, args.max_frames)]
    if len(frames) < 2:
        raise TdaError(f"{args.frames}: need at least two frames")
    ckpts = [str(resolve_checkpoint(c)) for c in args.checkpoint]
    written = visualize(ckpts, frames, parse_box(args.init), args.out, device=resolve_device(args.device),
                        cam_method=args.cam)
    print(f"wrote {len(written)} panels and panels.mp4 to {args.out}")
    return 0
