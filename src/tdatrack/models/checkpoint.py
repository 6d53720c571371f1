"""Checkpoints: the project format, and conversion of the official ones.

A project checkpoint is a plain mapping of tensors and built-in types, saved with
``torch.save`` (``.pt``/``.pth``) or as safetensors (``.safetensors``); it loads with
``torch.load(weights_only=True)`` or safetensors, so loading never executes code.
It records the tracker config (network + tracking hyper-parameters), so a path is
all a user passes. Configs written by earlier versions (the flat tracking keys) load as
they were: their keys are mapped to the current ones silently.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch

from ..config import (
    REMOVED,
    RENAMED,
    ModelConfig,
    SearchConfig,
    TrackConfig,
    TrackerConfig,
    from_dict,
    override,
    to_dict,
)
from ..errors import TdaError
from ..fileio import atomic_write  # noqa: F401  (re-exported: callers import it from here)
from .network import SCALE_BRANCH, TCTrackNet

FORMAT = "tdatrack-checkpoint"
TRAIN_FORMAT = "tdatrack-train"  # what `tdatrack train` writes every epoch (checkpoint_eK.pt, last.pt)
VERSION = 1

# modules the official network registers but never calls
_OFFICIAL_UNUSED = ("cross_attn.", "norm0.", "multihead_attn2.", "decoder.layers.{}.norm3.")


def save_checkpoint(path: str | Path, state_dict: dict[str, torch.Tensor], config: TrackerConfig,
                    meta: dict[str, Any] | None = None) -> Path:
    path = Path(path)
    tensors = {k: v.detach().cpu().contiguous() for k, v in state_dict.items()}
    info = {"format": FORMAT, "version": VERSION, "config": to_dict(config), "meta": dict(meta or {})}
    if path.suffix == ".safetensors":
        from safetensors.torch import save_file

        atomic_write(path, lambda tmp: save_file(tensors, tmp, metadata={"tdatrack": json.dumps(info)}))
    else:
        atomic_write(path, lambda tmp: torch.save({**info, "state_dict": tensors}, tmp))
    return path


def read_raw(path: str | Path) -> dict:
    """The stored record of any tdatrack checkpoint file (safetensors with its metadata, or a
    torch file of tensors and plain data), read without executing code; one-line errors."""
    path = Path(path)
    if not path.is_file():
        raise TdaError(f"checkpoint not found: {path}")
    if path.suffix == ".safetensors":
        from safetensors import safe_open

        try:
            with safe_open(str(path), framework="pt") as f:
                meta = f.metadata() or {}
                tensors = {k: f.get_tensor(k) for k in f.keys()}
        except Exception as exc:  # safetensors raises its own error types
            raise TdaError(f"cannot read checkpoint {path}: {exc}") from None
        if "tdatrack" in meta:
            info = json.loads(meta["tdatrack"])
            return {**info, "state_dict": tensors}
        return tensors
    try:
        return torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        full = str(exc)  # torch words its refusal on later lines ("Weights only load failed" first)
        if any(k in full for k in ("weights_only", "Weights only", "Unsupported global", "WeightsUnpickler")):
            raise TdaError(f"cannot read checkpoint {path}: it contains Python objects, "
                           "which tdatrack refuses to unpickle (only tensors and plain data load)") from None
        raise TdaError(f"cannot read checkpoint {path}: truncated or not a checkpoint ({msg[:120]})") from None


_read_raw = read_raw


def checkpoint_header(path: str | Path) -> dict:
    """The plain-data record of a checkpoint file -- its ``format`` marker, ``version``, configs,
    ``meta``: everything but the tensors -- read without loading them (safetensors: the metadata
    only; a torch file memory-mapped, unpickled with ``weights_only``, so no code runs). ``{}``
    for a file without a format marker (official weights) or one that cannot be read: the loader
    of the file then says what is wrong with it."""
    path = Path(path)
    if not path.is_file():
        return {}
    try:
        if path.suffix == ".safetensors":
            from safetensors import safe_open

            with safe_open(str(path), framework="pt") as f:
                raw = json.loads((f.metadata() or {}).get("tdatrack", "{}"))
        else:
            try:
                raw = torch.load(str(path), map_location="cpu", weights_only=True, mmap=True)
            except RuntimeError:  # a file of the legacy (non-zip) torch format cannot be mapped
                raw = torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception:  # unreadable: the format's own loader raises the one-line error
        return {}
    if not isinstance(raw, dict) or not isinstance(raw.get("format"), str):
        return {}
    return {k: v for k, v in raw.items() if k != "state_dict"}


# the NanoTrack v2 family's formats (models.nanotrack, models.tdanano: they import this module,
# so their markers are spelled here) and the names errors give them
NANO_FAMILY = {"tdatrack-nanotrack": "NanoTrack v2", "tdatrack-tdanano": "TDA-Nano"}


def checkpoint_format(path: str | Path) -> str | None:
    """The ``format`` marker a checkpoint file stores (``tdatrack-checkpoint``, ``tdatrack-train``,
    ``tdatrack-nanotrack``, ``tdatrack-tdanano``...), None without one (:func:`checkpoint_header`)."""
    return checkpoint_header(path).get("format")


def load_checkpoint(path: str | Path) -> tuple[dict[str, torch.Tensor], TrackerConfig, dict]:
    """(state_dict, config, meta) of a project checkpoint."""
    path = Path(path)
    return checkpoint_from_raw(_read_raw(path), path)


def checkpoint_from_raw(raw: Any, path: Path) -> tuple[dict[str, torch.Tensor], TrackerConfig, dict]:
    """:func:`load_checkpoint` on contents already read (``path`` names them in errors)."""
    if isinstance(raw, dict) and raw.get("format") == TRAIN_FORMAT:
        # a training checkpoint (checkpoint_eK.pt, last.pt): its tracker half
        cfg = raw.get("config", {})
        config = from_dict(TrackerConfig, {k: cfg[k] for k in ("model", "track") if k in cfg}, f"{path} config",
                           stored=True)
        state = {k.replace("module.", "", 1): v for k, v in raw.get("model", {}).items()}
        return state, config, {"epoch": raw.get("epoch"), "trained_with": "tdatrack train"}
    if isinstance(raw, dict) and raw.get("format") in NANO_FAMILY:
        raise TdaError(f"{path} is a {NANO_FAMILY[raw['format']]} checkpoint, not a TDA-Track/TCTrack one: "
                       "track with it through tdatrack.load_tracker (tdatrack track, test, eval, demo, bench); "
                       "this command takes the TCTrack family only")
    if not isinstance(raw, dict) or raw.get("format") != FORMAT:
        raise TdaError(f"{path} is not a tdatrack checkpoint; convert an official TDA-Track/TCTrack "
                       f"checkpoint first: tdatrack convert {path} OUT.pt")
    if int(raw.get("version", 0)) > VERSION:
        raise TdaError(f"{path}: checkpoint version {raw.get('version')} is newer than this tdatrack supports")
    config = from_dict(TrackerConfig, raw.get("config", {}), f"{path} config", stored=True)
    return raw["state_dict"], config, raw.get("meta", {})


def is_project_checkpoint(raw: Any) -> bool:
    """Contents written by tdatrack: a tracking checkpoint or a training one."""
    return isinstance(raw, dict) and raw.get("format") in (FORMAT, TRAIN_FORMAT)


def load_weights(path: str | Path) -> dict[str, torch.Tensor]:
    """The tracker's state_dict from any checkpoint tdatrack reads: a project one
    (tracking, or a training run's tracker half) or official TDA-Track / TCTrack weights."""
    path = Path(path)
    raw = _read_raw(path)
    if is_project_checkpoint(raw):
        return checkpoint_from_raw(raw, path)[0]
    return convert_official_state_dict(raw, str(path))


def build_model(state_dict: dict[str, torch.Tensor], config: TrackerConfig, source: str = "checkpoint"):
    """The network for ``config`` with ``state_dict`` loaded strictly, shapes checked."""
    model = TCTrackNet(config.model)
    check_state_dict(model.state_dict(), state_dict, source)
    model.load_state_dict(state_dict, strict=True)
    return model


def check_state_dict(expected: dict, got: dict, source: str) -> None:
    missing = [k for k in expected if k not in got]
    unexpected = [k for k in got if k not in expected]
    if missing or unexpected:
        parts = []
        if missing:
            parts.append(f"{len(missing)} missing keys (e.g. {missing[0]})")
        if unexpected:
            parts.append(f"{len(unexpected)} unexpected keys (e.g. {unexpected[0]})")
        if any(k.startswith(SCALE_BRANCH) for k in missing + unexpected):
            parts.append("the scale branch differs: set model.scale_branch and model.scale_branch_norm "
                         "as the checkpoint was trained")
        raise TdaError(f"{source}: weights do not match the TDA-Track network of its config: " + ", ".join(parts))
    for k, v in expected.items():
        if tuple(got[k].shape) != tuple(v.shape):
            raise TdaError(f"{source}: {k} has shape {tuple(got[k].shape)}, the network expects {tuple(v.shape)}")


# ----------------------------------------------------------------------------- official checkpoints

def _is_unused_official(key: str) -> bool:
    if ".cross_attn." in key or ".norm0." in key or ".multihead_attn2." in key:
        return True
    if ".decoder.layers." in key and ".norm3." in key:
        return True
    return key.startswith("align.") or ".align." in key  # optional align modules (built off by TDA)


def convert_official_state_dict(raw: Any, source: str = "checkpoint") -> dict[str, torch.Tensor]:
    """Official TDA-Track / TCTrack weights → this project's parameter layout."""
    if isinstance(raw, dict) and "state_dict" in raw and isinstance(raw["state_dict"], dict):
        raw = raw["state_dict"]
    if not isinstance(raw, dict) or not all(isinstance(v, torch.Tensor) for v in raw.values()):
        raise TdaError(f"{source}: not a state_dict (expected a mapping of names to tensors)")
    out: dict[str, torch.Tensor] = {}
    for key, value in raw.items():
        if key.startswith("module."):
            key = key[len("module."):]
        if _is_unused_official(key):
            continue
        if key.endswith(("temporalconv1.weight", "temporalconv2.weight")) and value.dim() == 6:
            value = value.reshape(value.shape[2:])  # (1, 1, Cout, Cin, k, k) → (Cout, Cin, k, k)
        elif key.endswith(("temporalconv1.bias", "temporalconv2.bias")) and value.dim() == 3:
            value = value.reshape(-1)
        out[key] = value
    return out


def official_config(**track_overrides) -> TrackerConfig:
    """Config for official weights: the legacy behaviours those weights were tuned with.
    ``track_overrides``: dotted keys under ``track`` (e.g. ``**{"search.lr": 0.2}``)."""
    track = TrackConfig(search=SearchConfig(score_mode="legacy", min_size=10.0, init_center="legacy"))
    return TrackerConfig(model=ModelConfig(legacy_layout=True), track=override(track, track_overrides))


def inspect_checkpoint(path: str | Path) -> dict:
    """What a checkpoint file holds, for `tdatrack info`: ``kind`` ("checkpoint", "training"
    or "official"), its ``config`` (for official weights: what :func:`convert_official` sets),
    ``meta``, ``old_keys`` (its tracking keys of an earlier version) and the tensor and parameter
    counts. Official weights are checked against the
    network they would load into."""
    path = Path(path)
    raw = _read_raw(path)
    old_keys: list[str] = []
    if is_project_checkpoint(raw):
        state, config, meta = checkpoint_from_raw(raw, path)
        kind = "training" if raw.get("format") == TRAIN_FORMAT else "checkpoint"
        version = raw.get("version")
        stored = raw.get("config", {}).get("track", {})
        old_keys = sorted(k for k in stored if k in RENAMED[TrackConfig] or k in REMOVED[TrackConfig])
    else:
        state, config, kind, version = convert_official_state_dict(raw, str(path)), official_config(), "official", None
        check_state_dict(TCTrackNet(config.model).state_dict(), state, str(path))
        meta = {}
    return {"kind": kind, "version": version, "config": config, "meta": meta, "old_keys": old_keys,
            "tensors": len(state), "parameters": int(sum(v.numel() for v in state.values()))}


def convert_official(src: str | Path, dst: str | Path, meta: dict | None = None) -> Path:
    src = Path(src)
    raw = _read_raw(src)
    if is_project_checkpoint(raw):
        raise TdaError(f"{src} is already a tdatrack checkpoint")
    state = convert_official_state_dict(raw, str(src))
    config = official_config()
    check_state_dict(TCTrackNet(config.model).state_dict(), state, str(src))
    info = {"converted_from": src.name, "source": "official TDA-Track/TCTrack weights"}
    info.update(meta or {})
    return save_checkpoint(dst, state, config, info)
