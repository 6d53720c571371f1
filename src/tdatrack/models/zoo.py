"""Shipped models: small checkpoints inside the package, addressed by name."""

from __future__ import annotations

from pathlib import Path

from ..errors import TdaError

WEIGHTS_DIR = Path(__file__).resolve().parent.parent / "weights"
DEFAULT_MODEL = "tda-nano"
# the default of what only the TCTrack family supports (ONNX export, tuning, visualisation)
DEFAULT_TCTRACK = "tda-tiny"


def shipped_models() -> dict[str, Path]:
    if not WEIGHTS_DIR.is_dir():
        return {}
    found = {}
    for p in sorted(WEIGHTS_DIR.iterdir()):
        if p.suffix in (".pt", ".safetensors"):
            found[p.stem] = p
    return found


def resolve_checkpoint(checkpoint: str | Path | None, default: str = DEFAULT_MODEL) -> Path:
    """A checkpoint path, or the name of a shipped model (``None``: the ``default`` one)."""
    models = shipped_models()
    if checkpoint is None:
        if default in models:
            return models[default]
        raise TdaError("no --checkpoint given and no shipped model is installed; "
                       "pass a checkpoint (convert official weights with `tdatrack convert`)")
    path = Path(checkpoint)
    if path.exists():
        return path
    if str(checkpoint) in models:
        return models[str(checkpoint)]
    known = ", ".join(models) or "none installed"
    raise TdaError(f"checkpoint not found: {checkpoint} (not a file; shipped models: {known})")
