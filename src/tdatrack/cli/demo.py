"""`tdatrack demo`: a synthetic night clip tracked by the shipped TDA model beside its
day-only baseline, their base (NanoTrack v2) and the OpenCV peers; writes the annotated video,
plots and scores."""

from __future__ import annotations

from pathlib import Path

from ..errors import TdaError
from .common import parse_size


# the TDA model, its day baseline (the same training without the adaptation) and their base
DEMO_MODELS = ("tda-nano", "baseline-nano", "nanotrack")


def register(sub) -> None:
    p = sub.add_parser("demo", help="track a synthetic night clip with the shipped models and peers",
                       description="Synthesise a night UAV clip (needs nothing but the package), track it with "
                                   "the shipped tda-nano, baseline-nano and nanotrack, CSRT and KCF, and write OUT/demo.mp4, the success "
                                   "and precision plots and the scores.")
    p.add_argument("--out", default="tdatrack-demo", help="output folder (default: ./tdatrack-demo)")
    p.add_argument("--frames", type=int, default=150, help="clip length")
    p.add_argument("--seed", type=int, default=7, help="scene seed")
    p.add_argument("--size", default="640x360", help="frame size WxH")
    p.add_argument("--checkpoint", action="append",
                   help="a model to run, repeat for several (default: tda-nano, baseline-nano and nanotrack)")
    p.add_argument("--peers", default="csrt,kcf", help="OpenCV peers, comma-separated ('' for none)")
    p.set_defaults(func=run)


def run(args) -> int:
    import numpy as np

    from ..data.benchmarks import open_benchmark
    from ..data.synth import synthesize
    from ..evaluation.metrics import evaluate
    from ..evaluation.report import format_table, to_json, write_json, write_plots
    from ..evaluation.runner import TrackerSpec, run_benchmark
    from ..models.zoo import resolve_checkpoint, shipped_models
    from ..tracking.draw import COLORS, VideoSink, draw_box, draw_text

    w, h = parse_size(args.size)
    if args.frames < 10:
        raise TdaError("--frames must be at least 10")
    ckpts = args.checkpoint or [n for n in DEMO_MODELS if n in shipped_models()]
    if not ckpts:
        raise TdaError("no shipped model is installed and no --checkpoint given")
    paths = [resolve_checkpoint(c) for c in ckpts]  # a bad name fails before anything is written
    out = Path(args.out)
    clip_root = out / "clip"
    synthesize(clip_root, sequences=1, frames=args.frames, domain="night", size=(w, h), seed=args.seed,
               overwrite=True)
    seq = open_benchmark(clip_root)[0]
    results_dir = out / "results"
    specs = [TrackerSpec("checkpoint", str(p)) for p in paths]
    names = [Path(c).stem if Path(c).stem != "model" else Path(c).parent.name for c in ckpts]
    specs += [TrackerSpec("peer", p.strip()) for p in args.peers.split(",") if p.strip()]
    names += [s.default_result_name() for s in specs[len(ckpts):]]
    fps = {}
    for spec, name in zip(specs, names):
        # a fresh run each time: the clip was just re-rendered
        for old in (results_dir / name).glob("*.txt"):
            old.unlink()
        summary = run_benchmark(spec, [seq], results_dir, name, progress=False, log=lambda *_: None)
        fps[name] = summary["per_sequence_fps"].get(seq.name, 0.0)
    boxes = {n: np.loadtxt(results_dir / n / f"{seq.name}.txt", delimiter=",").reshape(-1, 4) for n in names}
    scores = evaluate({seq.name: seq.gt}, {n: {seq.name: b} for n, b in boxes.items()}, "tda")
    table = format_table(scores, title=f"night clip {seq.name}: {len(seq)} frames {w}x{h}")
    (out / "scores.txt").write_text(table + "\n")
    write_json(str(out / "scores.json"), to_json(scores, "tda"))
    write_plots(scores, out / "plots")
    sink = VideoSink(out / "demo.mp4", 20, (w, h))
    for i in range(len(seq)):
        frame = seq.load_frame(i)
        draw_box(frame, seq.gt[i], (255, 255, 255), None, 1)
        for k, n in enumerate(names):
            draw_box(frame, boxes[n][i], COLORS[k % len(COLORS)], None, 2)
        for k, n in enumerate(names):
            draw_text(frame, n, org=(8, 20 + 18 * k), color=COLORS[k % len(COLORS)])
        draw_text(frame, "GT", org=(8, 20 + 18 * len(names)))
        sink.write(frame)
    sink.close()
    print(table)
    print("speed: " + ", ".join(f"{n} {fps[n]:.0f} FPS" for n in names))
    print(f"wrote {out / 'demo.mp4'}, {out / 'plots'}, {out / 'scores.json'}")
    return 0
