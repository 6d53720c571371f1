"""`tdatrack info CHECKPOINT`: what a checkpoint or an ONNX export holds, as YAML.

The config (network + tracking settings, each with its purpose as a comment) is printed as
the ``model:`` and ``track:`` sections a config file takes, then the provenance the file
records. Official TDA-Track/TCTrack weights show the config `tdatrack convert` would give them.
NanoTrack and TDA-Nano checkpoints show their format, parameter count, licence and notice, and
their own settings (TDA-Nano's ``model:``, the tracker's flat ``track:``).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("info", help="print a checkpoint's or ONNX export's config and provenance",
                       description="Print the config a checkpoint records (the network and the tracking "
                                   "settings, as YAML with each setting's purpose) and its provenance. Takes "
                                   "a checkpoint path, a shipped model name, an official TDA-Track/TCTrack "
                                   ".pth or an ONNX export folder (`tdatrack export`).")
    p.add_argument("checkpoint", help="checkpoint path, shipped model name, official .pth or ONNX export folder")
    p.add_argument("--no-comments", action="store_true", help="the config without the settings' comments")
    p.set_defaults(func=run)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _section(name: str, data: dict, flow: bool | None = None) -> str:
    """``data`` as a YAML section ``name:`` (anything YAML cannot write as its text); ``flow``:
    yaml's ``default_flow_style`` (None: innermost mappings on one line)."""
    import yaml

    plain = json.loads(json.dumps(data, default=str))
    return yaml.safe_dump({name: plain}, sort_keys=False, default_flow_style=flow, allow_unicode=True, width=100)


def _changed(default, config) -> str:
    """The settings where ``config`` differs from ``default``, as ``key=value``."""
    from ..config import leaves

    def value(cfg, key):
        for part in key.split("."):
            cfg = getattr(cfg, part)
        return cfg

    keys = [k for k in leaves(type(config)) if value(config, k) != value(default, k)]
    return ", ".join(f"{k}={json.dumps(value(config, k))}" for k in keys)


def describe(target: str, comments: bool = True) -> str:
    """The text `tdatrack info` prints for ``target``."""
    from ..config import TrackerConfig, to_yaml
    from ..models.zoo import shipped_models

    path = Path(target)
    if path.is_dir():
        return _describe_export(path, comments)
    from ..models.checkpoint import inspect_checkpoint
    from ..models.zoo import resolve_checkpoint

    path = resolve_checkpoint(target)
    shipped = shipped_models().get(str(target)) == path
    from ..models.checkpoint import checkpoint_format
    from ..models.nanotrack import FORMAT as NANOTRACK_FORMAT
    from ..models.tdanano import FORMAT as TDANANO_FORMAT

    if checkpoint_format(path) in (NANOTRACK_FORMAT, TDANANO_FORMAT):
        return _describe_nano(target, path, shipped, comments)
    info = inspect_checkpoint(path)
    config: TrackerConfig = info["config"]
    counts = f"{info['tensors']} tensors, {info['parameters']:,} parameters"
    head = [f"# {target}: {path}" if shipped else f"# {path}"]
    if info["kind"] == "official":
        head += [f"# an official TDA-Track/TCTrack checkpoint, not a tdatrack one ({counts}); its weights fit the",
                 f"# TCTrack network. `tdatrack convert {path} OUT.pt` would record this config, which sets",
                 f"# {_changed(TrackerConfig(), config)}: the conventions those weights were tuned with"]
    else:
        what = "a shipped model" if shipped else "a tdatrack checkpoint"
        if info["kind"] == "training":
            what = "a `tdatrack train` checkpoint (its tracker half)"
        version = f", format version {info['version']}" if info["version"] is not None else ""
        head.append(f"# {what}{version}; {counts}; sha256 {_sha256(path)}")
        if info["old_keys"]:
            head.append("# its tracking settings are stored under the flat names of an earlier version; they load "
                        "as below")
        if shipped and path.with_suffix(".yaml").is_file():
            head.append(f"# the same config beside the weights: {path.with_suffix('.yaml')}")
    text = "\n".join(head) + "\n" + to_yaml(config, comments)
    if info["meta"]:
        text += _section("meta", info["meta"])
    return text


def _describe_nano(target: str, path: Path, shipped: bool, comments: bool) -> str:
    """`tdatrack info` of a NanoTrack or TDA-Nano checkpoint: what it is, its size and licence,
    then its model (TDA-Nano) and track settings and its metadata."""
    from ..config import to_yaml, yaml_section
    from ..models.checkpoint import checkpoint_header
    from ..models.nanotrack import FORMAT as NANOTRACK_FORMAT
    from ..models.nanotrack import load_nanotrack
    from ..models.tdanano import load_tdanano
    from ..tracking.nano_tracker import NanoTrackConfig

    header = checkpoint_header(path)
    fmt, version = header.get("format"), header.get("version")
    if fmt == NANOTRACK_FORMAT:
        net, config, meta = load_nanotrack(path)  # the weights checked against the network
        what = (f"a NanoTrack v2 checkpoint (format {fmt}, version {version}, architecture "
                f"{header.get('architecture')}: OpenCV's cv2.TrackerNano network, converted from its ONNX files)")
        tracker = "NanoTracker (cv2.TrackerNano's crops and post-processing)"
        temporal = ""
    else:
        net, config, meta = load_tdanano(path)
        n_temporal = sum(p.numel() for p in net.temporal_parameters())
        what = (f"a TDA-Nano checkpoint (format {fmt}, version {version}: {header.get('base')} with TDA-Track's "
                "temporal calibration and memory)")
        tracker = "TDANanoTracker (NanoTracker's crops and post-processing, the temporal state carried)"
        temporal = f" ({n_temporal:,} of them in the temporal modules)"
    state = net.state_dict()
    params = int(sum(v.numel() for v in state.values()))
    track = NanoTrackConfig.from_dict(config, f"{path} config")
    licence = meta.get("license", "not recorded")
    head = [f"# {target}: {path}" if shipped else f"# {path}",
            f"# {what}; {len(state)} tensors, {params:,} parameters{temporal}; sha256 {_sha256(path)}",
            (f"# tracker: {tracker}; `tdatrack test --checkpoint` and tdatrack.load_tracker run it "
             "(torch back-end, fp32); --set KEY=VALUE takes the track settings below"),
            f"# licence: {licence}" + ("; its notice (meta.notice) stays with the weights and any copy of them"
                                       if meta.get("notice") else "")]
    text = "\n".join(head) + "\n"
    if fmt != NANOTRACK_FORMAT:
        text += yaml_section("model", to_yaml(net.config, comments))
    text += yaml_section("track", to_yaml(track, comments))
    if meta:
        text += _section("meta", meta, flow=False)  # block style: the notice reads as text
    return text


def _describe_export(root: Path, comments: bool) -> str:
    from ..config import to_yaml
    from ..errors import TdaError
    from ..export.onnx import META_FILE
    from ..tracking.onnx_backend import OnnxBundle

    if not (root / META_FILE).is_file():
        raise TdaError(f"{root} is a folder without {META_FILE}: not an ONNX export (`tdatrack export` writes one)")
    bundle = OnnxBundle.open(root)
    meta = dict(bundle.meta)
    variants = ", ".join(bundle.variants()) or "none"
    head = [f"# {root}", f"# a tdatrack ONNX export, format version {meta.get('version')}, opset "
                         f"{meta.get('opset')}; variants: {variants}"]
    rest = {k: v for k, v in meta.items() if k not in ("format", "version", "config")}
    return "\n".join(head) + "\n" + to_yaml(bundle.config, comments) + _section("export", rest)


def run(args) -> int:
    print(describe(args.checkpoint, comments=not args.no_comments), end="")
    return 0
