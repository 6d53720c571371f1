"""The shipped models beside the OpenCV peers: synthetic night test scenes and real UAV123 clips.

    python benchmarks/shipped_scores.py [--work runs/shipped-scores] [--workers 2]
                                        [--json benchmarks/results/shipped_scores.json]

Renders the unseen night test scenes of benchmarks/make_tiny_models.sh (24 at seed 9100 and 72
at seed 9200, 150 frames at 640x360; never used to choose anything in this script), runs the
shipped tda-tiny and baseline-tiny, CSRT, KCF and, where $TDATRACK_SHARED/models holds their ONNX
files, NanoTrack v2 and OpenCV's ViT tracker over them and over the real UAV123 clips of
$TDATRACK_SHARED/data/uav123-mini (day footage), with 1 torch thread per worker so the boxes do
not depend on --workers. Scores are the vision4robotics toolkit's (tdatrack eval --protocol tda);
per-scene paired comparisons (bootstrap interval of the mean change) and the share of frames
lost (tdatrack eval --robustness) go into the result file. Runs resume: finished sequences are
not tracked again.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from tdatrack.data.benchmarks import open_benchmark  # noqa: E402
from tdatrack.data.synth import synthesize  # noqa: E402
from tdatrack.evaluation.compare import paired_comparison  # noqa: E402
from tdatrack.evaluation.metrics import evaluate  # noqa: E402
from tdatrack.evaluation.robustness import robustness  # noqa: E402
from tdatrack.evaluation.runner import TrackerSpec, run_trackers  # noqa: E402
from tdatrack.provenance import write_result  # noqa: E402

SETS = {"test24": (24, 9100), "test72": (72, 9200)}
MODELS = ("tda-tiny", "baseline-tiny")
PEERS = ("csrt", "kcf", "nanotrack", "vittrack")


def sets(work: Path, shared: Path | None, chosen: set[str]) -> dict[str, list]:
    out = {}
    for name, (n, seed) in SETS.items():
        if name not in chosen:
            continue
        root = work / "data" / name
        if not (root / "meta.json").is_file():
            synthesize(root, sequences=n, frames=150, domain="night", size=(640, 360), seed=seed, workers=2)
        out[name] = open_benchmark(root)
    if "uav123" in chosen and shared and (shared / "data" / "uav123-mini").is_dir():
        out["uav123"] = open_benchmark(shared / "data" / "uav123-mini")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, default=ROOT / "runs" / "shipped-scores")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", type=Path, default=ROOT / "benchmarks" / "results" / "shipped_scores.json")
    ap.add_argument("--sets", default="test24,test72,uav123", help="which of test24, test72, uav123")
    args = ap.parse_args(argv)
    chosen = {s.strip() for s in args.sets.split(",") if s.strip()}
    if not chosen <= {*SETS, "uav123"}:
        ap.error(f"--sets: unknown {sorted(chosen - {*SETS, 'uav123'})}")
    shared = Path(os.environ["TDATRACK_SHARED"]) if os.environ.get("TDATRACK_SHARED") else ROOT.parent / "shared"
    shared = shared if shared.is_dir() else None
    models_dir = shared / "models" if shared else None
    specs = {m: TrackerSpec("checkpoint", m) for m in MODELS}
    for p in PEERS:
        if p in ("nanotrack", "vittrack") and not models_dir:
            continue
        spec = TrackerSpec("peer", p, model_dir=str(models_dir) if models_dir else None)
        specs[spec.default_result_name()] = spec
    data = {k: v for k, v in sets(args.work, shared, chosen).items()}
    figures = {"sets": {}, "trackers": list(specs)}
    for set_name, seqs in data.items():
        results = args.work / "results" / set_name
        boxes = run_trackers(specs, seqs, results, workers=args.workers)
        gts = {s.name: s.gt for s in seqs}
        scores = evaluate(gts, boxes, "tda")
        per = {t: {s: v["success"] for s, v in r.per_sequence().items()} for t, r in scores.items()}
        entry = {"sequences": len(seqs), "domain": "day (real)" if set_name == "uav123" else "night (synthetic)",
                 "trackers": {}, "paired": {}}
        for t, r in scores.items():
            rob = robustness(gts, boxes[t], tracker=t)
            entry["trackers"][t] = {"success": r.success(), "precision": r.precision(),
                                    "norm_precision": r.norm_precision(), "lost_fraction": rob.lost_fraction,
                                    "per_sequence": per[t]}
        for t, base in (("tda-tiny", "CSRT"), ("tda-tiny", "baseline-tiny"), ("tda-tiny", "NanoTrack")):
            if t in per and base in per:
                c = paired_comparison(per[t], per[base], tracker=t, baseline=base)
                entry["paired"][f"{t} vs {base}"] = {"change": c.mean_change, "better": c.better, "worse": c.worse,
                                                     "low": c.low, "high": c.high, "sequences": c.sequences}
        figures["sets"][set_name] = entry
        print(f"{set_name}: " + ", ".join(f"{t} {v['success']:.3f}" for t, v in entry["trackers"].items()), flush=True)
    # the two synthetic test sets together, as the docs quote them
    tests = [k for k in SETS if k in figures["sets"]]
    if len(tests) == len(SETS):
        merged = {t: {} for t in specs}
        for k in tests:
            for t in specs:
                merged[t].update({f"{k}/{s}": v for s, v in figures["sets"][k]["trackers"][t]["per_sequence"].items()})
        total = {"sequences": sum(figures["sets"][k]["sequences"] for k in tests), "trackers": {}, "paired": {}}
        for t in specs:
            v = list(merged[t].values())
            lost = [figures["sets"][k]["trackers"][t]["lost_fraction"] * figures["sets"][k]["sequences"] for k in tests]
            total["trackers"][t] = {"success": sum(v) / len(v), "lost_fraction": sum(lost) / total["sequences"]}
        for t, base in (("tda-tiny", "CSRT"), ("tda-tiny", "baseline-tiny"), ("tda-tiny", "NanoTrack")):
            if base in merged:
                c = paired_comparison(merged[t], merged[base], tracker=t, baseline=base)
                total["paired"][f"{t} vs {base}"] = {"change": c.mean_change, "better": c.better, "worse": c.worse,
                                                     "low": c.low, "high": c.high, "sequences": c.sequences}
        figures["sets"]["test96"] = total
    write_result(args.json, figures, argv=["python", "benchmarks/shipped_scores.py", *(argv or sys.argv[1:])])
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
