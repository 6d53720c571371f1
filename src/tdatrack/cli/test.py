"""`tdatrack test`: run a tracker over a benchmark (one-pass evaluation results)."""

from __future__ import annotations

from ..errors import TdaError
from .common import add_backend, add_device, check_backend, parse_sets


def register(sub) -> None:
    p = sub.add_parser("test", help="run a tracker over a benchmark and write result files",
                       description="Run our model (--checkpoint) or an OpenCV peer (--tracker) over every "
                                   "sequence of a benchmark. Writes RESULTS/<name>/<seq>.txt; a rerun skips "
                                   "finished sequences. Score them with `tdatrack eval`.")
    who = p.add_mutually_exclusive_group()
    who.add_argument("--checkpoint", help="checkpoint path or shipped model name (default: tda-nano)")
    who.add_argument("--tracker", choices=["csrt", "kcf", "mil", "nanotrack", "vittrack"], help="an OpenCV peer")
    p.add_argument("--model-dir", help="folder with the NanoTrack / ViTTrack ONNX files")
    p.add_argument("--root", required=True, help="benchmark root folder")
    p.add_argument("--dataset", default=None, help="dataset name (default: detected from the layout)")
    p.add_argument("--out", required=True, help="results folder; files go to OUT/<name>/<seq>.txt")
    p.add_argument("--name", default=None, help="result name (default: the tracker or checkpoint name)")
    p.add_argument("--sequence", action="append", help="run only this sequence (repeatable)")
    p.add_argument("--workers", type=int, default=1, help="sequences run in parallel processes")
    p.add_argument("--exact", action="store_true", help="the official floating-point op order")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a tracking setting, e.g. --set search.penalty_k=0.06 (repeatable)")
    add_backend(p)
    p.add_argument("--realtime", type=float, default=None, metavar="FPS",
                   help="latency-aware evaluation: the video plays at FPS, the tracker takes the newest frame "
                        "and every frame is scored with the latest result finished before it arrived "
                        "(TCTrack's online protocol); results go to OUT/<name>-rt<FPS>/")
    add_device(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..data.benchmarks import open_benchmark
    from ..evaluation.runner import TrackerSpec, run_benchmark

    if args.workers < 1:
        raise TdaError("--workers must be at least 1")
    if args.realtime is not None:
        from ..evaluation.realtime import check_fps

        check_fps(args.realtime)
        if args.workers > 1:
            raise TdaError("--realtime runs one sequence at a time (parallel workers would distort the latency); "
                           "drop --workers")
    check_backend(args, peer=bool(args.tracker))
    seqs = open_benchmark(args.root, args.dataset)
    if args.sequence:
        names = {s.name for s in seqs}
        missing = [n for n in args.sequence if n not in names]
        if missing:
            raise TdaError(f"--sequence {missing[0]!r} is not in {args.root}")
        seqs = [s for s in seqs if s.name in set(args.sequence)]
    if not seqs:
        raise TdaError(f"no sequences found in {args.root}")
    if args.tracker:
        spec = TrackerSpec("peer", args.tracker, model_dir=args.model_dir)
    elif args.backend == "onnx":
        spec = TrackerSpec("onnx", str(args.onnx), precision=args.precision or "fp32", provider=args.provider,
                           threads=args.threads, overrides=parse_sets(args.set))
        spec.build()  # fail fast on a bad export folder
    else:
        from ..devices import resolve_device
        from ..models.zoo import resolve_checkpoint

        path = resolve_checkpoint(args.checkpoint)
        resolve_device(args.device)
        spec = TrackerSpec("checkpoint", str(path), device=args.device, exact=args.exact,
                           overrides=parse_sets(args.set), precision=args.precision or "fp32")
        spec.build()  # fail fast on a bad checkpoint or override, before any sequence runs
    summary = run_benchmark(spec, seqs, args.out, args.name, workers=args.workers, realtime=args.realtime,
                            threads=args.threads)
    line = (f"{summary['ran']} sequences tracked, {summary['sequences']} in all; results in {summary['out']}; "
            f"mean {summary['mean_fps']:.1f} FPS")
    if args.realtime:
        line += f" (latency-aware at {args.realtime:g} FPS)"
    print(line)
    return 0
