"""`tdatrack convert OFFICIAL.pth OUT.pt`: official TDA-Track/TCTrack weights → project checkpoint."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("convert", help="convert an official TDA-Track/TCTrack checkpoint",
                       description="Convert an official TDA-Track or TCTrack checkpoint (a state_dict or "
                                   "{'state_dict': ...}, with or without 'module.' prefixes) into a tdatrack "
                                   "checkpoint that records its config, with the legacy behaviours those "
                                   "weights need switched on.")
    p.add_argument("source", help="official .pth file")
    p.add_argument("out", help="output checkpoint (.pt or .safetensors)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..models.checkpoint import convert_official

    out = convert_official(args.source, args.out)
    print(f"wrote {out} (legacy_layout, legacy score mixing and 10 px minimum size switched on)")
    return 0
