"""Argument helpers shared by the verbs."""

from __future__ import annotations

from ..errors import TdaError


def parse_box(text: str, what: str = "--init") -> tuple[float, float, float, float]:
    parts = [p for p in text.replace(" ", ",").split(",") if p]
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise TdaError(f"{what} must be x,y,w,h numbers, got {text!r}") from None
    if len(values) != 4:
        raise TdaError(f"{what} must have 4 values x,y,w,h, got {len(values)}: {text!r}")
    return values  # type: ignore[return-value]


def parse_sets(items: list[str] | None) -> dict:
    """``--set key=value`` tracking overrides → dict with YAML-parsed values."""
    import yaml

    out = {}
    for item in items or []:
        if "=" not in item:
            raise TdaError(f"--set {item!r}: expected key=value")
        key, raw = item.split("=", 1)
        key = key.strip()
        if key.startswith("track."):
            key = key[len("track."):]
        out[key] = yaml.safe_load(raw)
    return out


def add_device(parser) -> None:
    parser.add_argument("--device", default=None, help="cpu, cuda or cuda:N (default: cuda when available)")
