"""`tdatrack export`: ONNX graphs of the tracker with the temporal state as explicit I/O."""

from __future__ import annotations

from ..errors import TdaError
from .common import parse_box


def register(sub) -> None:
    p = sub.add_parser(
        "export", help="export the tracker to ONNX (template step + per-frame step, explicit state)",
        description="Write init.onnx (template crop + first search crop -> state) and step.onnx "
                    "(search crop + state -> raw maps + next state), a float16 variant, optionally an "
                    "int8 one, and tdatrack-onnx.json (geometry, hyper-parameters, shapes). Run them with "
                    "`tdatrack track/test --backend onnx --onnx DIR`, or with TensorRT (docs/deploy.md).")
    p.add_argument("--checkpoint", default=None, help="checkpoint path or shipped model name (default: tda-tiny; the TCTrack family only)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--opset", type=int, default=17, help="ONNX opset (at least 17; default 17)")
    p.add_argument("--no-fp16", action="store_true", help="skip the float16 variant")
    p.add_argument("--int8", action="store_true",
                   help="also write step_int8.onnx: backbone convolutions quantised by ONNX Runtime (QDQ)")
    p.add_argument("--int8-scope", choices=["spatial", "backbone", "all"], default="backbone",
                   help="which convolutions int8 covers: spatial (block1-3; least lossy), backbone (+ the temporal "
                        "convs; default: faster, lossier), all (+ heads)")
    cal = p.add_mutually_exclusive_group()
    cal.add_argument("--calib-video", help="int8 calibration: a video file")
    cal.add_argument("--calib-frames", help="int8 calibration: a folder of frames")
    p.add_argument("--calib-init", help="int8 calibration: the first-frame box x,y,w,h")
    p.add_argument("--calib-max-frames", type=int, default=64, help="int8 calibration frames to use (default 64)")
    p.add_argument("--xcorr", choices=["matmul", "taps"], default="matmul",
                   help="how the correlation is written: matmul (Gather + batched MatMul on matrices the init "
                        "graph builds from the template once; default) or taps (Slice/Mul/Add only)")
    p.add_argument("--no-verify", action="store_true", help="skip the ONNX Runtime vs torch check")
    p.set_defaults(func=run)


def _calibration(args):
    if not (args.calib_video or args.calib_frames):
        if args.calib_init:
            raise TdaError("--calib-init needs --calib-video or --calib-frames")
        return None
    if not args.int8:
        raise TdaError("--calib-video/--calib-frames only matter with --int8")
    if not args.calib_init:
        raise TdaError("--calib-video/--calib-frames need --calib-init x,y,w,h (the target in the first frame)")
    if args.calib_max_frames < 2:
        raise TdaError("--calib-max-frames must be at least 2")
    from ..data.video import FrameSource

    box = parse_box(args.calib_init, "--calib-init")
    source = FrameSource(video=args.calib_video, frames=args.calib_frames)
    frames = []
    try:
        for frame in source:
            frames.append(frame)
            if len(frames) >= args.calib_max_frames:
                break
    finally:
        source.close()
    if len(frames) < 2:
        raise TdaError("int8 calibration needs at least 2 frames")
    return frames, box


def run(args) -> int:
    from ..export.onnx import export_onnx
    from ..models.checkpoint import build_model, load_checkpoint
    from ..models.zoo import DEFAULT_TCTRACK, resolve_checkpoint

    if args.opset < 17:
        raise TdaError(f"--opset must be at least 17, got {args.opset}")
    calibration = _calibration(args)
    path = resolve_checkpoint(args.checkpoint, default=DEFAULT_TCTRACK)
    state, cfg, _ = load_checkpoint(path)
    model = build_model(state, cfg, str(path))
    meta = export_onnx(model, cfg.track, args.out, opset=args.opset, fp16=not args.no_fp16, int8=args.int8,
                       int8_scope=args.int8_scope, calibration=calibration, source=path.name, xcorr=args.xcorr,
                       verify=not args.no_verify, log=print)
    print(f"exported {path.name} to {args.out}: variants {', '.join(meta['files'])}, opset {args.opset}")
    return 0
