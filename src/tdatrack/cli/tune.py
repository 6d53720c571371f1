"""`tdatrack tune`: search tracking hyper-parameters on a validation benchmark."""

from __future__ import annotations

from ..errors import TdaError
from .common import add_device


def register(sub) -> None:
    p = sub.add_parser(
        "tune", help="search tracking hyper-parameters (penalty, window, lr...) on a validation benchmark",
        description="Run a checkpoint over a validation benchmark once per candidate of --space and rank the "
                    "candidates by --metric. key=v1,v2,... gives a grid; key=low:high (or low:high:log) a range "
                    "for random search with --trials N. The checkpoint's own values are always trial 0. Resumable: "
                    "a rerun skips finished trials. Tune on sequences your test set does not contain.")
    p.add_argument("--checkpoint", help="checkpoint path or shipped model name (default: tda-tiny; the TCTrack family only)")
    p.add_argument("--root", required=True, help="validation benchmark folder")
    p.add_argument("--dataset", default=None, help="dataset name (default: detected from the layout)")
    p.add_argument("--space", action="append", required=True, metavar="KEY=VALUES",
                   help="a searched setting, e.g. search.penalty_k=0.04,0.1,0.2 or search.lr=0.05:0.5 (repeatable)")
    p.add_argument("--out", required=True, help="work folder: trials.csv and one result folder per trial")
    p.add_argument("--trials", type=int, default=None, help="random draws (needed when a dimension is a range)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random draws (default 0)")
    # tdatrack.evaluation.tune.METRICS, spelled out: importing it (numpy) would slow every `--help`
    p.add_argument("--metric", default="success", choices=["success", "precision", "norm_precision"],
                   help="what to maximise (default: success)")
    p.add_argument("--protocol", default="tda", choices=["tda", "pysot", "got10k"], help="metric conventions")
    p.add_argument("--workers", type=int, default=1, help="sequences run in parallel processes")
    p.add_argument("--threads", type=int, default=None,
                   help="torch threads of each process (default: the cores, shared among --workers); "
                        "the same count gives the same boxes whatever --workers is")
    p.add_argument("--top", type=int, default=10, help="rows of the ranking printed (default 10)")
    p.add_argument("--save", metavar="OUT.pt", help="write a copy of the checkpoint carrying the best values")
    add_device(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..data.benchmarks import open_benchmark
    from ..evaluation.tune import changed, format_trials, parse_space, save_tuned, tune

    if args.workers < 1:
        raise TdaError("--workers must be at least 1")
    if args.threads is not None and args.threads < 1:
        raise TdaError("--threads must be at least 1")
    if args.trials is not None and args.trials < 1:
        raise TdaError("--trials must be at least 1")
    space = parse_space(args.space)
    seqs = open_benchmark(args.root, args.dataset)
    if not seqs:
        raise TdaError(f"no sequences found in {args.root}")
    result = tune(args.checkpoint, seqs, space, args.out, trials=args.trials, seed=args.seed, metric=args.metric,
                  protocol=args.protocol, workers=args.workers, device=args.device, threads=args.threads)
    print()
    print(f"{len(result.trials)} trials on {len(seqs)} sequences of {args.root}, ranked by {args.metric} "
          f"(* the checkpoint's own values)")
    print(format_trials(result, args.top))
    best, ref = result.best, result.reference
    gain = best.score(args.metric) - ref.score(args.metric)
    diff = changed(best.params, ref.params)
    if diff:
        sets = " ".join(f"--set {k}={'null' if v is None else format(v, 'g')}" for k, v in diff.items())
        print(f"\nbest: {sets}  ({args.metric} {best.score(args.metric):.3f}, {gain:+.3f} over the checkpoint's own)")
    else:
        print(f"\nbest: the checkpoint's own values ({args.metric} {best.score(args.metric):.3f})")
    if args.save:
        save_tuned(args.checkpoint, diff, args.save,
                   {"root": str(args.root), "metric": args.metric, "score": best.score(args.metric),
                    "reference_score": ref.score(args.metric)})
        print(f"wrote {args.save}")
    return 0
