"""What camera-motion compensation (``track.camera_motion``) changes: success with it off,
on without the check (``camera_motion_check=None``: the camera's motion always applies) and
on with it (the default: the unmoved search kept when clearly better), per benchmark and
checkpoint, the scenes each mode wins and loses against off, and the cost per frame.

    python benchmarks/camera_motion.py --roots data/synth-val24/night data/synth-test24/night \
        --checkpoints tda-tiny baseline-tiny [--workers 2]

Every other tracking value is the checkpoint's own. Figures: benchmarks/ablation.md.
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np


def _run(job):
    checkpoint, mode, seq = job
    import torch

    from tdatrack.tracking.tracker import Tracker

    torch.set_num_threads(1)  # one sequence per process
    on = mode != "off"
    extra = {"camera_motion_check": None} if mode == "unchecked" else {}
    trk = Tracker.from_checkpoint(checkpoint, device="cpu", camera_motion=on, **extra)
    boxes = np.zeros((len(seq), 4))
    steps = []  # ms a frame, camera estimate included
    for i in range(len(seq)):
        image = seq.load_frame(i)
        if i == 0:
            trk.init(image, seq.init_box)
            boxes[0] = seq.init_box
        else:
            boxes[i] = trk.track(image)[0]
            t = trk.timings
            steps.append(t.get("camera", 0.0) + t["crop"] + t["network"] + t["post"])
    return boxes, float(np.median(steps)) if steps else 0.0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--roots", nargs="+", required=True, help="benchmark folders")
    p.add_argument("--checkpoints", nargs="+", default=["tda-tiny"], help="paths or shipped model names")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--protocol", default="tda")
    args = p.parse_args(argv)

    from tdatrack.data.benchmarks import open_benchmark
    from tdatrack.errors import TdaError
    from tdatrack.evaluation.metrics import evaluate_tracker

    try:
        benches = {r: open_benchmark(r) for r in args.roots}
    except TdaError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    modes = ("off", "unchecked", "checked")
    print(f"{'benchmark':34} {'checkpoint':14} " + " ".join(f"{m:>9}" for m in modes)
          + "  better/worse (unchecked, checked)  ms/frame (off, unchecked, checked)")
    with ProcessPoolExecutor(args.workers) as pool:
        for root, seqs in benches.items():
            names, gts = [s.name for s in seqs], [s.gt for s in seqs]
            for ck in args.checkpoints:
                per, ms = {}, {}
                for mode in modes:
                    out = list(pool.map(_run, [(ck, mode, s) for s in seqs]))
                    r = evaluate_tracker(ck, gts, [o[0] for o in out], args.protocol, names)
                    per[mode] = (r.success(), r.success_curves.mean(1))
                    ms[mode] = 1e3 * float(np.median([o[1] for o in out]))
                counts = []
                for mode in modes[1:]:
                    d = per[mode][1] - per["off"][1]
                    counts.append(f"{int((d > 0.02).sum())}/{int((d < -0.02).sum())}")
                label = str(Path(root))[-34:]
                print(f"{label:34} {Path(ck).stem:14} " + " ".join(f"{per[m][0]:9.3f}" for m in modes)
                      + f"  {counts[0]:>8} {counts[1]:>8}" + " " * 18 + " ".join(f"{ms[m]:6.1f}" for m in modes),
                      flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
