"""Tracking speed of the NanoTrack v2 family on this machine: each checkpoint's ``track`` call
on a real clip, against NanoTrack itself (the base) in the same run (issue #41: >= 60 FPS on
2 cores).

    python benchmarks/nano_speed.py --model NAME=CHECKPOINT [--model ...] [--threads 2]
        [--frames 120] [--rounds 8] [--clip uav123-mini/boat1] [--json FILE]

The frames are decoded once, before timing (a camera hands the tracker decoded frames). The
trackers run interleaved, round after round, so a busy moment of a shared machine falls on all
of them alike; the first round is a warm-up. Reported: the median time of one ``track`` call
(crop, network, decoding, the temporal state's update), the 10th and 90th percentiles, FPS from
the median, and each model's median relative to the first one named. OpenCV's own
``cv2.TrackerNano`` on the same ONNX files is timed beside them when the shared models are
there. The result file records the CPU, its flags and the load average (tdatrack.provenance).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from nano_scores import parse_models  # noqa: E402  (this folder: the same --model rules)

from tdatrack.data.benchmarks import open_benchmark  # noqa: E402
from tdatrack.errors import TdaError  # noqa: E402
from tdatrack.mining.gapfill import find_nanotrack  # noqa: E402
from tdatrack.provenance import write_result  # noqa: E402
from tdatrack.tracking.factory import tracker_from_checkpoint  # noqa: E402
from tdatrack.tracking.peers import OpenCVTracker  # noqa: E402


def time_track(tracker, frames, box) -> np.ndarray:
    tracker.init(frames[0], box)
    out = np.empty(len(frames) - 1)
    for i, f in enumerate(frames[1:]):
        t = time.perf_counter()
        tracker.track(f)
        out[i] = time.perf_counter() - t
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", action="append", required=True, metavar="NAME=CHECKPOINT")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--clip", default="uav123-mini/boat1", help="BENCHMARK/SEQUENCE under $TDATRACK_SHARED/data")
    ap.add_argument("--json", type=Path, default=ROOT / "benchmarks" / "results" / "nano_speed.json")
    args = ap.parse_args(argv)
    shared = Path(os.environ.get("TDATRACK_SHARED", ROOT.parent / "shared"))
    try:
        models = parse_models(args.model)
        bench, _, seq_name = args.clip.rpartition("/")
        seqs = {s.name: s for s in open_benchmark(shared / "data" / bench)}
        if seq_name not in seqs:
            raise TdaError(f"--clip: no sequence {seq_name!r} in {shared / 'data' / bench}")
    except TdaError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    seq = seqs[seq_name]
    frames = [seq.load_frame(i) for i in range(min(args.frames, len(seq)))]
    box = tuple(float(v) for v in seq.gt[0])
    trackers = {name: tracker_from_checkpoint(path) for name, path in models.items()}
    if find_nanotrack(shared / "models") is not None:
        trackers["cv2.TrackerNano"] = OpenCVTracker("nanotrack", str(shared / "models"))
    times: dict[str, list[np.ndarray]] = {k: [] for k in trackers}
    for r in range(args.rounds):
        for name, tr in trackers.items():
            t = time_track(tr, frames, box)
            if r:  # round 0 warms up
                times[name].append(t)
    first = next(iter(models))
    alls = {k: np.concatenate(v) for k, v in times.items()}
    med = {k: float(np.median(v)) for k, v in alls.items()}
    rows = {}
    for k, allt in alls.items():
        rows[k] = {"median_ms": med[k] * 1e3, "p10_ms": float(np.percentile(allt, 10)) * 1e3,
                   "p90_ms": float(np.percentile(allt, 90)) * 1e3, "fps": 1.0 / med[k],
                   "relative_to_" + first: med[k] / med[first], "calls": int(allt.size)}
        print(f"{k:18s} median {rows[k]['median_ms']:6.2f} ms  p10 {rows[k]['p10_ms']:6.2f}  "
              f"p90 {rows[k]['p90_ms']:6.2f}  {rows[k]['fps']:6.1f} FPS  x{med[k] / med[first]:.3f}", flush=True)
    figures = {"clip": args.clip, "frame_size": list(frames[0].shape[1::-1]), "threads": args.threads,
               "rounds": args.rounds - 1, "frames": len(frames), "models": models, "trackers": rows}
    write_result(args.json, figures, argv=["python", "benchmarks/nano_speed.py", *(argv or sys.argv[1:])])
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
