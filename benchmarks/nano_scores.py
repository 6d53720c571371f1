"""The NanoTrack v2 family at night and by day: TDA-Nano, its day baseline and its base beside
the OpenCV peers, on validation or test sets that no model was trained on (issue #41).

    python benchmarks/nano_scores.py --split val|test --model NAME=CHECKPOINT [--model ...]
        [--peers csrt,kcf] [--work runs/nano-scores] [--workers 2] [--json FILE]

``--model`` names the checkpoints to score (a NanoTrack checkpoint of
benchmarks/convert_nanotrack.py, a TDA-Nano one of ``tdatrack train arch=tdanano``, a shipped
model's name, any checkpoint ``tdatrack test`` reads). The sets are built under ``--work/data``
from fixed seeds when missing (deterministic; the real ones from $TDATRACK_SHARED/data):

* ``--split val`` (the sets every choice of issue #41 was made on):
  ``synth-night`` 12 night scenes of ``tdatrack synth`` (seed 9300), ``nightsim`` 12 scenes of the
  second generator on procedural grounds (seed 5100), ``synth-day`` the same 12 synth scenes by day,
  ``synth-dark`` those day scenes through the physical low-light camera (seed 9300);
* ``--split test`` (run once the models were chosen): ``synth-night`` 24 scenes (seed 9700),
  ``nightsim`` 24 scenes (seed 5200), ``nightsim-dicm`` 12 scenes over the real low-light DICM
  photographs (seed 5300), ``dark-real`` the real day clips of the shared data (UAV123 boat1,
  building4, wakeboard7; OTB Crossing; VOT bag) through the physical low-light camera of
  ``tdatrack data darken`` (seed 11), ``day-real`` the same clips as they are.

Seeds 9300 (val) and 9100 / 9200 (older test sets, studied before) are not test seeds here.
Training used ``tdatrack synth`` seed 100 only. Each tracker runs with one torch thread per
worker so the boxes do not depend on ``--workers``; scores are the vision4robotics toolkit's
(``tdatrack eval --protocol tda``). The result file holds each set's success, precision and
per-sequence success, the night mean over the night sets (each set weighted equally), and paired
comparisons (bootstrap interval of the mean change per sequence) of each model against the
first one named and against each other. Runs resume: finished sequences are not tracked again.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from tdatrack.config import from_dict, to_dict  # noqa: E402
from tdatrack.data.benchmarks import open_benchmark  # noqa: E402
from tdatrack.data.lowlight import darken_benchmark  # noqa: E402
from tdatrack.data.nightsim import NightSimConfig, write_benchmark  # noqa: E402
from tdatrack.data.synth import synthesize  # noqa: E402
from tdatrack.errors import TdaError  # noqa: E402
from tdatrack.evaluation.compare import paired_comparison  # noqa: E402
from tdatrack.evaluation.metrics import evaluate  # noqa: E402
from tdatrack.evaluation.runner import TrackerSpec, run_trackers  # noqa: E402
from tdatrack.provenance import write_result  # noqa: E402

REAL = ("data/uav123-mini", "data/otb", "data/vot")
# name -> (kind, sequences, seed, domain)
SPLITS = {
    "val": {
        "synth-night": ("synth", 12, 9300, "night"),
        "nightsim": ("nightsim", 12, 5100, "night"),
        "synth-day": ("synth", 12, 9300, "day"),
        # the same day scenes through the physical low-light camera of `tdatrack data darken`:
        # the kind of night that "dark-real" tests, on validation scenes
        "synth-dark": ("synth-dark", 12, 9300, "night"),
    },
    "test": {
        "synth-night": ("synth", 24, 9700, "night"),
        "nightsim": ("nightsim", 24, 5200, "night"),
        "nightsim-dicm": ("nightsim-dicm", 12, 5300, "night"),
        "dark-real": ("dark", 0, 11, "night"),
        "day-real": ("real", 0, 0, "day"),
    },
}


def _synth(data: Path, n: int, seed: int) -> Path:
    """``tdatrack synth`` seed ``seed`` (day and night) under ``data``, written when missing."""
    root = data / f"synth-{seed}"
    if not (root / "night" / "meta.json").is_file():
        synthesize(root, sequences=n, frames=150, domain="both", size=(640, 360), seed=seed, workers=2)
    return root


def build_set(work: Path, shared: Path | None, split: str, name: str) -> list | None:
    """The sequences of one set (built under ``work/data`` when missing), None when its
    material (the shared data) is not there."""
    kind, n, seed, domain = SPLITS[split][name]
    data = work / "data"
    if kind == "synth":
        return open_benchmark(_synth(data, n, seed) / domain)
    if kind == "synth-dark":  # the synth day scenes through the physical low-light camera
        root = data / f"synth-dark-{seed}"
        if not (root / "meta.json").is_file():
            darken_benchmark(_synth(data, n, seed) / "day", root, seed)
        return open_benchmark(root)
    if kind in ("nightsim", "nightsim-dicm"):
        backgrounds = None
        if kind == "nightsim-dicm":
            if shared is None or not (shared / "data" / "lowlight" / "DICM").is_dir():
                return None
            backgrounds = str(shared / "data" / "lowlight" / "DICM")
        root = data / f"{kind}-{seed}"
        if not (root / "meta.json").is_file():
            cfg = from_dict(NightSimConfig, dict(to_dict(NightSimConfig()), width=640, height=360, frames=150,
                                                 backgrounds=backgrounds), "nightsim")
            write_benchmark(root, cfg, n, seed, 2, None)
        return open_benchmark(root)
    if shared is None:
        return None
    sources = [shared / s for s in REAL if (shared / s).is_dir()]
    if not sources:
        return None
    seqs = []
    for src in sources:
        if kind == "dark":
            root = data / f"dark-{seed}" / src.name
            if not (root / "meta.json").is_file():
                darken_benchmark(src, root, seed)
            seqs += open_benchmark(root)
        else:
            seqs += open_benchmark(src)
    return seqs


def score_set(work: Path, shared: Path | None, split: str, name: str, specs: dict[str, TrackerSpec],
              workers: int) -> tuple[list, dict] | None:
    """One set's sequences and each tracker's scores on them (the tda protocol; boxes cached
    under ``work/results/SPLIT/NAME``), None when its material is not there."""
    seqs = build_set(work, shared, split, name)
    if seqs is None:
        return None
    boxes = run_trackers(specs, seqs, work / "results" / split / name, workers=workers)
    return seqs, evaluate({s.name: s.gt for s in seqs}, boxes, "tda")


def shared_dir() -> Path | None:
    """$TDATRACK_SHARED, else the shared folder beside the repository; None where neither is."""
    shared = Path(os.environ["TDATRACK_SHARED"]) if os.environ.get("TDATRACK_SHARED") else ROOT.parent / "shared"
    return shared if shared.is_dir() else None


def parse_models(items: list[str]) -> dict[str, str]:
    out = {}
    for item in items:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise TdaError(f"--model {item!r}: expected NAME=CHECKPOINT")
        if name in out:
            raise TdaError(f"--model {name!r} given twice")
        out[name] = path
    return out


def _paired(a: dict, b: dict, ta: str, tb: str) -> dict:
    c = paired_comparison(a, b, tracker=ta, baseline=tb)
    return {"change": c.mean_change, "relative": c.mean_change / max(1e-12, float(np.mean(list(b.values())))),
            "better": c.better, "worse": c.worse, "low": c.low, "high": c.high, "sequences": c.sequences}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", choices=sorted(SPLITS), required=True)
    ap.add_argument("--model", action="append", default=[], metavar="NAME=CHECKPOINT", required=True)
    ap.add_argument("--peers", default="csrt,kcf", help="OpenCV peers, comma-separated ('' for none)")
    ap.add_argument("--sets", default="", help="a comma-separated subset of the split's sets")
    ap.add_argument("--work", type=Path, default=ROOT / "runs" / "nano-scores")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", type=Path, default=None,
                    help="result file (default benchmarks/results/nano_scores_<split>.json)")
    args = ap.parse_args(argv)
    try:
        models = parse_models(args.model)
        for name in models:
            if name in ("CSRT", "KCF", "MIL"):
                raise TdaError(f"--model {name}: that name is an OpenCV peer's")
        peers = [p.strip() for p in args.peers.split(",") if p.strip()]
        chosen = [s.strip() for s in args.sets.split(",") if s.strip()] or list(SPLITS[args.split])
        if bad := [s for s in chosen if s not in SPLITS[args.split]]:
            raise TdaError(f"--sets: {bad[0]!r} is not a set of split {args.split} ({', '.join(SPLITS[args.split])})")
    except TdaError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    shared = shared_dir()
    specs = {name: TrackerSpec("checkpoint", path) for name, path in models.items()}
    for p in peers:
        spec = TrackerSpec("peer", p)
        specs[spec.default_result_name()] = spec
    json_path = args.json or ROOT / "benchmarks" / "results" / f"nano_scores_{args.split}.json"
    figures = {"split": args.split, "models": models, "trackers": list(specs), "sets": {}}
    for set_name in chosen:
        scored = score_set(args.work, shared, args.split, set_name, specs, args.workers)
        if scored is None:
            print(f"{set_name}: skipped (no shared data)", flush=True)
            continue
        seqs, scores = scored
        per = {t: {s: v["success"] for s, v in r.per_sequence().items()} for t, r in scores.items()}
        kind, n, seed, domain = SPLITS[args.split][set_name]
        entry = {"sequences": len(seqs), "domain": domain, "kind": kind, "seed": seed, "trackers": {}}
        for t, r in scores.items():
            entry["trackers"][t] = {"success": r.success(), "precision": r.precision(),
                                    "norm_precision": r.norm_precision(), "per_sequence": per[t]}
        names = list(models)
        entry["paired"] = {f"{a} vs {b}": _paired(per[a], per[b], a, b)
                           for i, a in enumerate(names) for b in names[:i]}
        figures["sets"][set_name] = entry
        print(f"{set_name} ({domain}, {len(seqs)}): " + ", ".join(
            f"{t} {v['success']:.3f}" for t, v in entry["trackers"].items()), flush=True)
    night = [k for k, v in figures["sets"].items() if v["domain"] == "night"]
    if night:
        figures["night_mean"] = {t: float(np.mean([figures["sets"][k]["trackers"][t]["success"] for k in night]))
                                 for t in specs}
        figures["night_sets"] = night
        print("night mean: " + ", ".join(f"{t} {v:.3f}" for t, v in figures["night_mean"].items()))
    write_result(json_path, figures, argv=["python", "benchmarks/nano_scores.py", *(argv or sys.argv[1:])])
    print(f"wrote {json_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
