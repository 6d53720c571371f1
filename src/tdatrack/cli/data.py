"""`tdatrack data crop`: build the 511-pixel crop cache + train.json from any reader."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("data", help="training-data tools (crop cache)")
    s = p.add_subparsers(dest="data_verb", metavar="ACTION")
    c = s.add_parser("crop", help="build OUT/crop511/<video>/<frame>.00.x.jpg and OUT/train.json")
    c.add_argument("--root", required=True, help="dataset root (any benchmark layout, GOT-10k, LaSOT, synth)")
    c.add_argument("--dataset", default=None, help="reader name (default: detected)")
    c.add_argument("--out", required=True)
    c.add_argument("--workers", type=int, default=1)
    c.set_defaults(func=run_crop)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def run_crop(args) -> int:
    from ..data.train_sets import build_crop_cache

    path = build_crop_cache(args.root, args.out, args.dataset, workers=max(1, args.workers))
    print(f"wrote {path}")
    return 0
