"""How much a seed alone moves a TDA-Nano recipe on the validation sets, against what the
adaptation moves it (issue #41): several seeds of each recipe, each trained and scored alike.

    python benchmarks/nano_seeds.py --work WORKDIR --recipe NAME=PRESET[,KEY=VALUE...]
        [--recipe ...] --seeds 1,2,3 [--workers 2] [--json FILE]

Each recipe is trained once per seed: ``tdatrack train --config PRESET KEY=VALUE... seed=S
out=runs/seeds/NAME-sS`` run in WORKDIR (where the presets' relative paths point:
benchmarks/make_nano_models.sh's WORKDIR). A run whose ``model.pt`` exists is not trained again
(a run of an earlier study, or one put there by hand), a killed one resumes from its
``last.pt``. Every run is then scored on the validation sets of benchmarks/nano_scores.py
(``--split val``; the test sets are never touched here). A seed changes the order and the
crops of the training clips and the discriminator's start, nothing else.

The result file holds each run's success per set and its night mean (the night sets weighted
equally, as nano_scores), each recipe's mean and standard deviation over its seeds, and for
every pair of recipes the difference of their mean night means, relative to the second, with
a 95 % Welch t-interval over the seeds. Same seed, same thread count, same CPU: the same runs.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path

import numpy as np
from scipy import stats

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from nano_scores import SPLITS, score_set, shared_dir  # noqa: E402  (this folder: the same validation sets)

from tdatrack.errors import TdaError  # noqa: E402
from tdatrack.evaluation.runner import TrackerSpec  # noqa: E402
from tdatrack.provenance import write_result  # noqa: E402
from tdatrack.train.config import load_train_config  # noqa: E402
from tdatrack.train.trainer import Trainer  # noqa: E402


def parse_recipe(item: str) -> tuple[str, str, list[str]]:
    """NAME=PRESET[,KEY=VALUE...] -> (name, preset, overrides)."""
    name, sep, rest = item.partition("=")
    parts = [p.strip() for p in rest.split(",") if p.strip()]
    if not sep or not name or not parts or "=" in parts[0]:
        raise TdaError(f"--recipe {item!r}: expected NAME=PRESET[,KEY=VALUE...]")
    if "-s" in name or not name.replace("_", "").replace("-", "").isalnum():
        raise TdaError(f"--recipe {item!r}: a name of letters, digits, _ and - without '-s'")
    if bad := [p for p in parts[1:] if "=" not in p or p.startswith(("seed=", "out="))]:
        raise TdaError(f"--recipe {item!r}: {bad[0]!r} is not a KEY=VALUE override (seed and out are set here)")
    return name, parts[0], parts[1:]


def train_run(work: Path, preset: str, overrides: list[str], seed: int, out: Path) -> Path:
    """The run's model.pt, trained (or resumed) in ``work`` when it is not there."""
    model = out / "model.pt"
    if model.is_file():
        return model
    with contextlib.chdir(work):
        cfg = load_train_config(preset, [*overrides, f"seed={seed}", f"out={out}"])
        trainer = Trainer(cfg, resume=(out / "last.pt").is_file())
        print(f"training {out.name} ({preset} {' '.join(overrides)} seed={seed})", flush=True)
        trainer.train()
    if not model.is_file():
        raise TdaError(f"{out}: training ended without model.pt")
    return model


def welch(a: list[float], b: list[float]) -> dict:
    """mean(a) - mean(b), relative to mean(b), with a 95 % Welch t-interval (None below 2 each)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    diff = float(a.mean() - b.mean())
    out = {"difference": diff, "relative": diff / float(b.mean()), "low": None, "high": None}
    if len(a) >= 2 and len(b) >= 2 and (a.var() + b.var()) > 0:
        ci = stats.ttest_ind(a, b, equal_var=False).confidence_interval(0.95)
        out.update(low=float(ci.low), high=float(ci.high))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, required=True, help="make_nano_models.sh's WORKDIR")
    ap.add_argument("--recipe", action="append", default=[], required=True, metavar="NAME=PRESET[,KEY=VALUE...]")
    ap.add_argument("--seeds", default="1,2,3", help="comma-separated training seeds")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", type=Path, default=ROOT / "benchmarks" / "results" / "nano_seeds.json")
    args = ap.parse_args(argv)
    try:
        recipes = [parse_recipe(r) for r in args.recipe]
        if len({r[0] for r in recipes}) != len(recipes):
            raise TdaError("--recipe: a name given twice")
        try:
            seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
        except ValueError:
            seeds = []
        if not seeds or len(set(seeds)) != len(seeds):
            raise TdaError(f"--seeds {args.seeds!r}: distinct comma-separated integers")
        work = args.work.resolve()
        if not work.is_dir():
            raise TdaError(f"--work {args.work}: no such folder")
    except TdaError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    runs, origin = {}, {}  # run name -> model.pt, (recipe, seed)
    for name, preset, overrides in recipes:
        for s in seeds:
            runs[f"{name}-s{s}"] = train_run(work, preset, overrides, s, work / "runs" / "seeds" / f"{name}-s{s}")
            origin[f"{name}-s{s}"] = (name, s)
    shared = shared_dir()
    specs = {k: TrackerSpec("checkpoint", str(p)) for k, p in runs.items()}
    sets = {}
    for set_name, (_, _, _, domain) in SPLITS["val"].items():
        seqs, scores = score_set(work, shared, "val", set_name, specs, args.workers)  # val needs no shared data
        sets[set_name] = {"domain": domain, "sequences": len(seqs),
                          "success": {k: float(r.success()) for k, r in scores.items()}}
        print(f"{set_name}: " + ", ".join(f"{k} {v:.3f}" for k, v in sets[set_name]["success"].items()), flush=True)
    night = [k for k, v in sets.items() if v["domain"] == "night"]
    per_run = {k: {"recipe": origin[k][0], "seed": origin[k][1],
                   "night_mean": float(np.mean([sets[n]["success"][k] for n in night])),
                   "day_mean": float(np.mean([v["success"][k] for v in sets.values() if v["domain"] == "day"]))}
               for k in runs}
    summary = {}
    for name, preset, overrides in recipes:
        nm = [per_run[f"{name}-s{s}"]["night_mean"] for s in seeds]
        dm = [per_run[f"{name}-s{s}"]["day_mean"] for s in seeds]
        summary[name] = {"preset": preset, "overrides": overrides, "seeds": seeds,
                         "night_mean": float(np.mean(nm)), "night_std": float(np.std(nm, ddof=1)) if len(nm) > 1 else 0.0,
                         "night_range": [float(min(nm)), float(max(nm))],
                         "day_mean": float(np.mean(dm)), "day_std": float(np.std(dm, ddof=1)) if len(dm) > 1 else 0.0}
    pairs = {}
    for i, (a, *_) in enumerate(recipes):
        for b, *_ in recipes[:i]:
            pairs[f"{a} vs {b}"] = welch([per_run[f"{a}-s{s}"]["night_mean"] for s in seeds],
                                         [per_run[f"{b}-s{s}"]["night_mean"] for s in seeds])
    for name, v in summary.items():
        print(f"{name}: night mean {v['night_mean']:.3f} ± {v['night_std']:.3f} over seeds {seeds} "
              f"({v['night_range'][0]:.3f}–{v['night_range'][1]:.3f}); day {v['day_mean']:.3f}")
    for k, v in pairs.items():
        ci = f" (95 % {v['low']:+.3f} … {v['high']:+.3f})" if v["low"] is not None else ""
        print(f"{k}: {v['difference']:+.3f}, {100 * v['relative']:+.1f} %{ci}")
    figures = {"split": "val", "night_sets": night, "sets": sets, "runs": per_run, "recipes": summary, "pairs": pairs}
    write_result(args.json, figures, argv=["python", "benchmarks/nano_seeds.py", *(argv or sys.argv[1:])])
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
