"""One entry point for a ready tracker: :func:`load_tracker`."""

from __future__ import annotations

from pathlib import Path

import torch

from ..devices import resolve_device
from ..errors import TdaError
from ..models.checkpoint import checkpoint_format
from ..models.nanotrack import FORMAT as NANOTRACK_FORMAT
from ..models.tdanano import FORMAT as TDANANO_FORMAT
from ..models.zoo import DEFAULT_MODEL, shipped_models
from .nano_tracker import NanoTracker
from .onnx_backend import PRECISIONS as ONNX_PRECISIONS
from .onnx_backend import PROVIDERS
from .tdanano_tracker import TDANanoTracker
from .torch_backend import TORCH_PRECISIONS
from .tracker import Tracker

BACKENDS = ("auto", "torch", "fused", "onnx")

# checkpoint families with a tracker of their own, by the format marker their files store
NANO_TRACKERS: dict[str, type[NanoTracker]] = {NANOTRACK_FORMAT: NanoTracker, TDANANO_FORMAT: TDANanoTracker}
FAMILY_NAMES = {NANOTRACK_FORMAT: "NanoTrack", TDANANO_FORMAT: "TDA-Nano"}


def nano_checkpoint(source: str | Path | None) -> tuple[str, Path] | None:
    """(format, path) when ``source`` (a path or a shipped model's name) is a NanoTrack or
    TDA-Nano checkpoint -- told by the format marker the file stores, read without loading its
    tensors or running code -- else None (a TDA-Track/TCTrack checkpoint, a folder, a missing
    file: the caller's usual path handles them)."""
    if source is None:
        return None
    path = Path(source)
    if not path.is_file():
        path = shipped_models().get(str(source))
        if path is None:
            return None
    fmt = checkpoint_format(path)
    return (fmt, path) if fmt in NANO_TRACKERS else None


def _nano_tracker(fmt: str, path: Path, *, device: str | None, backend: str, precision: str, exact: bool,
                  threads: int | None, provider: str | None, overrides: dict) -> NanoTracker:
    """The tracker of a NanoTrack / TDA-Nano checkpoint; the options only the TDA-Track network
    has are one-line errors naming them."""
    name = FAMILY_NAMES[fmt]
    what = f"{path} is a {name} checkpoint"
    if backend not in ("auto", "torch"):
        raise TdaError(f"{what}: it runs on the torch back-end only, not backend {backend!r} (--backend)")
    if exact:
        raise TdaError(f"{what}: exact (--exact, TDA-Track's official op order) does not apply; its tracker "
                       "always does cv2.TrackerNano's float32 arithmetic")
    if precision != "fp32":
        raise TdaError(f"{what}: precision {precision!r} (--precision) is not available; it runs in fp32")
    if provider is not None:
        raise TdaError(f"{what}: provider (--provider) is for the onnx back-end")
    if threads is not None:
        torch.set_num_threads(threads)
    return NANO_TRACKERS[fmt].from_checkpoint(path, device=resolve_device(device), **overrides)


def tracker_from_checkpoint(checkpoint: str | Path | None = None, *, device: str | None = None, fast: bool = True,
                            exact: bool = False, precision: str = "fp32", **track_overrides):
    """:meth:`Tracker.from_checkpoint <tdatrack.tracking.tracker.Tracker.from_checkpoint>` for
    a checkpoint of any family (None: the default model): a NanoTrack or TDA-Nano one gives its
    :class:`~tdatrack.tracking.nano_tracker.NanoTracker` /
    :class:`~tdatrack.tracking.tdanano_tracker.TDANanoTracker` (``fast`` ignored: there is one
    engine), any other goes to ``Tracker.from_checkpoint`` with the same arguments."""
    nano = nano_checkpoint(DEFAULT_MODEL if checkpoint is None else checkpoint)
    if nano is not None:
        return _nano_tracker(*nano, device=device, backend="torch", precision=precision, exact=exact, threads=None,
                             provider=None, overrides=track_overrides)
    return Tracker.from_checkpoint(checkpoint, device=device, fast=fast, exact=exact, precision=precision,
                                   **track_overrides)


def load_tracker(source: str | Path | None = None, *, device: str | None = None, backend: str = "auto",
                 precision: str = "fp32", exact: bool = False, threads: int | None = None,
                 provider: str | None = None, **track_overrides) -> Tracker | NanoTracker:
    """A :class:`~tdatrack.tracking.tracker.Tracker` on ``source``: a checkpoint path, the
    name of a shipped model (None: the default one) or an ONNX export folder (one with
    ``tdatrack-onnx.json``, from ``tdatrack export``).

    ``backend``: "fused" (the fused torch engine: BatchNorm folded, channels-last,
    Winograd), "torch" (the network as it is; with ``exact`` bit-identical to the
    official tracker), "onnx" (ONNX Runtime on an export folder) or "auto" (onnx for a
    folder, torch with ``exact``, fused otherwise). ``precision``: fp32 or bf16 (fused)
    for torch, fp32, fp16 or int8 for onnx. ``device``: cpu, cuda[:N] or auto for
    torch; for onnx, cuda picks the CUDA provider unless ``provider`` (cpu, cuda,
    tensorrt) is given. ``threads``: ONNX Runtime's intra-op threads; for torch,
    torch's process-wide count (set here). ``track_overrides`` replace tracking
    hyper-parameters of the checkpoint or export.

    A NanoTrack checkpoint (``benchmarks/convert_nanotrack.py``) or a TDA-Nano one
    (:func:`~tdatrack.models.tdanano.save_tdanano`), told by the format marker it stores,
    gives a :class:`~tdatrack.tracking.nano_tracker.NanoTracker` /
    :class:`~tdatrack.tracking.tdanano_tracker.TDANanoTracker`: backend "torch" (or "auto"),
    fp32, not ``exact``; ``track_overrides`` are its flat settings
    (:class:`~tdatrack.tracking.nano_tracker.NanoTrackConfig`, e.g. ``penalty_k=0.06``).
    """
    if backend not in BACKENDS:
        raise TdaError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if threads is not None and threads < 1:
        raise TdaError(f"threads must be at least 1, got {threads}")
    if source is None and backend != "onnx":
        source = DEFAULT_MODEL
    nano = None if source is None or Path(source).is_dir() else nano_checkpoint(source)
    if nano is not None:
        return _nano_tracker(*nano, device=device, backend=backend, precision=precision, exact=exact,
                             threads=threads, provider=provider, overrides=track_overrides)
    if backend == "auto":
        if source is not None and Path(source).is_dir():
            backend = "onnx"
        else:
            backend = "torch" if exact else "fused"
    if backend == "onnx":
        if exact:
            raise TdaError("exact needs the torch back-end (the official op order), not onnx")
        if precision not in ONNX_PRECISIONS:
            raise TdaError(f"precision for the onnx back-end must be one of {', '.join(ONNX_PRECISIONS)}, "
                           f"got {precision!r}")
        if source is None:
            raise TdaError("the onnx back-end needs an export folder (write one with `tdatrack export`)")
        if provider is None:
            provider = "cuda" if device is not None and str(device).startswith("cuda") else "cpu"
        elif provider not in PROVIDERS:
            raise TdaError(f"provider must be one of {', '.join(PROVIDERS)}, got {provider!r}")
        return Tracker.from_onnx(source, precision=precision, provider=provider, threads=threads, **track_overrides)
    if provider is not None:
        raise TdaError(f"provider is for the onnx back-end, not {backend}")
    if source is not None and Path(source).is_dir():
        raise TdaError(f"{source} is a folder: the {backend} back-end loads a checkpoint (an export folder "
                       "runs with backend='onnx')")
    if precision not in TORCH_PRECISIONS:
        raise TdaError(f"precision for the {backend} back-end must be fp32 or bf16, got {precision!r}")
    if backend == "fused" and exact:
        raise TdaError("exact (the official op order) runs on the torch back-end, not fused")
    if backend == "torch" and precision != "fp32":
        raise TdaError(f"precision {precision} needs the fused back-end")
    if threads is not None:
        torch.set_num_threads(threads)
    return Tracker.from_checkpoint(source, device=device, fast=backend == "fused", exact=exact, precision=precision,
                                   **track_overrides)
