"""`tdatrack benchmark`: build a benchmark folder from videos + annotations; print its statistics."""

from __future__ import annotations

from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser("benchmark", help="build a benchmark folder / print benchmark statistics",
                              description="Build or inspect a benchmark folder (data_seq/ + anno/).")
    sub = p.add_subparsers(dest="benchmark_cmd", metavar="CMD", required=True)
    b = sub.add_parser("build", help="lay out videos + annotations as a benchmark folder",
                       description="Write OUT/data_seq/<seq>/000001.jpg..., OUT/anno/<seq>.txt and "
                                   "OUT/attributes.json (ARC, FM, IV, LAI, SV), then print the statistics.")
    b.add_argument("--out", required=True, help="benchmark folder to create or extend")
    b.add_argument("--videos", nargs="+", required=True, metavar="FILE|DIR",
                   help="video files, frame folders, or folders of them (sequence name = file/folder name)")
    b.add_argument("--annotations", nargs="+", required=True, metavar="FILE|DIR",
                   help="<seq>.txt files (x,y,w,h per frame) or a folder of them")
    b.add_argument("--jpeg-quality", type=int, default=95)
    b.set_defaults(func=run_build)
    s = sub.add_parser("stats", help="sequences, frames and attribute counts of a benchmark")
    s.add_argument("--root", required=True, help="benchmark folder")
    s.add_argument("--dataset", help="dataset layout/name (default: detected)")
    s.set_defaults(func=run_stats)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def run_build(args) -> int:
    from ..data.build import build_benchmark, stats_rows, stats_table
    from ..data.benchmarks import open_benchmark
    from ..errors import TdaError

    if not 1 <= args.jpeg_quality <= 100:
        raise TdaError(f"--jpeg-quality must be 1..100, got {args.jpeg_quality}")
    rows = build_benchmark(args.out, args.videos, args.annotations, args.jpeg_quality)
    print(f"added {len(rows)} sequences to {args.out}")
    print(stats_table(stats_rows(open_benchmark(args.out, "folder", with_frames=False)), Path(args.out).name))
    return 0


def run_stats(args) -> int:
    from ..data.build import stats_rows, stats_table
    from ..data.benchmarks import open_benchmark

    seqs = open_benchmark(args.root, args.dataset, with_frames=False)
    print(stats_table(stats_rows(seqs), Path(args.root).resolve().name))
    return 0
