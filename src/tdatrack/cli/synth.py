"""`tdatrack synth`: procedural day/night UAV tracking benchmarks with exact GT."""

from __future__ import annotations

import sys
import time

from ..errors import TdaError
from .common import parse_size




def register(sub) -> None:
    p = sub.add_parser(
        "synth", help="generate synthetic day/night UAV sequences with exact ground truth",
        description="Render procedural UAV tracking scenes (cars, people, bikes on streets built from "
                    "photo textures) by day and by night. With --domain both, OUT/day and OUT/night are "
                    "two benchmark folders holding the same scenes and identical GT; otherwise OUT is the "
                    "benchmark folder (data_seq/<seq>/000001.jpg, anno/<seq>.txt, attributes.json, "
                    "meta.json). Same options, same bytes. An interrupted run resumes when repeated.")
    p.add_argument("out", metavar="OUT", help="output folder")
    p.add_argument("--sequences", type=int, default=8, help="number of scenes (default 8)")
    p.add_argument("--frames", type=int, default=150, help="frames per sequence (default 150)")
    p.add_argument("--domain", default="both", help="day, night or both (default both)")
    p.add_argument("--size", default="640x360", help="frame size WIDTHxHEIGHT (default 640x360)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--workers", type=int, default=0,
                   help="parallel processes (default: one per CPU core); the output doesn't depend on it")
    p.add_argument("--overwrite", action="store_true", help="replace a synthetic benchmark already in OUT")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..data.synth import synthesize

    size = parse_size(args.size)
    if args.workers < 0:
        raise TdaError(f"--workers must be 0 (auto) or positive, got {args.workers}")
    t0 = time.perf_counter()

    def progress(name, info):
        print(f"{name} ({info['kind']}) written", file=sys.stderr, flush=True)

    roots = synthesize(args.out, sequences=args.sequences, frames=args.frames, domain=args.domain,
                       size=size, seed=args.seed, workers=args.workers, overwrite=args.overwrite,
                       progress=progress)
    dt = time.perf_counter() - t0
    where = ", ".join(str(r) for r in roots)
    print(f"{args.sequences} sequences x {args.frames} frames in {where} ({dt:.1f} s)")
    return 0
