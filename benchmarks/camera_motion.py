"""What camera-motion compensation (``track.camera_motion``) changes: success with it off
and on, per benchmark and checkpoint, the scenes it wins and loses, and its cost per frame.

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
    checkpoint, on, seq = job
    import torch

    from tdatrack.tracking.tracker import Tracker

    torch.set_num_threads(1)  # one sequence per process
    trk = Tracker.from_checkpoint(checkpoint, device="cpu", camera_motion=on)
    boxes = np.zeros((len(seq), 4))
    cam = []
    for i in range(len(seq)):
        image = seq.load_frame(i)
        if i == 0:
            trk.init(image, seq.init_box)
            boxes[0] = seq.init_box
        else:
            boxes[i] = trk.track(image)[0]
            cam.append(trk.timings.get("camera", 0.0))  # only timed when on
    return boxes, float(np.median(cam)) if cam else 0.0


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
    print(f"{'benchmark':34} {'checkpoint':14} {'off':>6} {'on':>6} {'change':>7}  better/worse  camera ms/frame")
    with ProcessPoolExecutor(args.workers) as pool:
        for root, seqs in benches.items():
            names, gts = [s.name for s in seqs], [s.gt for s in seqs]
            for ck in args.checkpoints:
                per, ms = {}, 0.0
                for on in (False, True):
                    out = list(pool.map(_run, [(ck, on, s) for s in seqs]))
                    r = evaluate_tracker(ck, gts, [o[0] for o in out], args.protocol, names)
                    per[on] = (r.success(), r.success_curves.mean(1))
                    if on:
                        ms = 1e3 * float(np.median([o[1] for o in out]))
                d = per[True][1] - per[False][1]
                label = str(Path(root))[-34:]
                print(f"{label:34} {Path(ck).stem:14} {per[False][0]:6.3f} {per[True][0]:6.3f} "
                      f"{per[True][0] - per[False][0]:+7.3f}  {int((d > 0.02).sum()):>6}/{int((d < -0.02).sum()):<5}  "
                      f"{ms:8.2f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
