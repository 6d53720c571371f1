"""Typed configuration: dataclasses, YAML files over them, unknown keys rejected.

A config is a tree of dataclasses. :func:`load` reads a YAML file and applies
``key=value`` overrides with dotted paths, e.g. ``track.search.penalty_k=0.06``; `--set`
goes through the same parser (:func:`parse_override`) and loader (:func:`override`). Every
key must exist in the dataclass: a typo is an error that names the key, never a silently
ignored setting. The tracking sections declare each setting's purpose and allowed values
with its field (:func:`setting`), and one validator (:func:`validate`) enforces them.
"""

from __future__ import annotations

import dataclasses
import functools
import types
import typing
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import yaml

from .errors import TdaError


@dataclass
class ModelConfig:
    """The TCTrack network (temporal AlexNet + AT-Trans) that TDA-Track trains."""

    exemplar_size: int = 127  # template crop side (pixels)
    instance_size: int = 287  # search crop side (pixels)
    # output channels of block1, block2, block3, temporalconv1, temporalconv2
    channels: tuple[int, int, int, int, int] = (96, 256, 384, 384, 256)
    d_model: int = 192  # transformer width (channels of the similarity feature)
    nhead: int = 6
    num_encoder_layers: int = 1
    num_decoder_layers: int = 2
    dim_feedforward: int = 384
    dropout: float = 0.1
    tif_hidden: int = 32  # bottleneck of the TIF modulation's channel gate
    head_convs: int = 4  # conv-BN-ReLU blocks in each of the cls and loc towers
    # Reproduce the official code's two `.view` shuffles; needed by the published
    # weights, wrong for anything trained here.
    legacy_layout: bool = False
    # A scale branch: the search features themselves (not only their correlation with the
    # template) added to the regression tower's input. The correlation keeps where the target is
    # but little of how large it is: a linear probe reads the target's size from the search
    # features (held-out R^2 0.58) and not from the correlation (benchmarks/ablation.md). Off in
    # TCTrack and the official weights.
    scale_branch: bool = False
    # With scale_branch: each search feature map normalised per channel over the crop (instance
    # norm, no affine) before the branch. Night shrinks the features' spread (a third of the
    # day's at block1), and the correlation cancels part of that shift; the raw branch does not.
    scale_branch_norm: bool = False

    def __post_init__(self):
        if self.scale_branch_norm and not self.scale_branch:
            raise TdaError("model.scale_branch_norm needs model.scale_branch: true")


# ----------------------------------------------------------------------------- declared fields


class DeprecatedKeyWarning(DeprecationWarning):
    """A config key under its old name, or a removed option at its off value (ignored)."""


def setting(default: Any, doc: str, *, bounds: str | None = None, choices: tuple | None = None) -> Any:
    """A config field: its default, what it is for (one line) and the values it may take.

    ``bounds``: an interval such as ``"[0, 1]"`` or ``"(0, inf)"``; ``choices``: the allowed
    values. Whether None is allowed comes from the type (``float | None``). :func:`validate`
    enforces all three."""
    return field(default=default, metadata={"doc": doc, "bounds": bounds, "choices": choices})


def section(factory: type, doc: str) -> Any:
    """A nested config section (a dataclass) and what it is for."""
    return field(default_factory=factory, metadata={"doc": doc})


@functools.lru_cache(maxsize=None)
def _interval(text: str) -> tuple[float, float, bool, bool]:
    """``"[0, 1]"`` → (0.0, 1.0, closed low, closed high)."""
    low, high = (float(v) for v in text[1:-1].split(","))
    return low, high, text[0] == "[", text[-1] == "]"


@functools.lru_cache(maxsize=None)
def _hints(cls: type) -> dict:
    return typing.get_type_hints(cls)


def _optional(tp: Any) -> tuple[Any, bool]:
    """(the type without None, whether None is allowed)."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return (args[0] if len(args) == 1 else tp), len(args) < len(typing.get_args(tp))
    return tp, False


def validate(obj: Any, where: str) -> None:
    """Check every declared field of the dataclass ``obj``: its type (an integral number for a
    float field becomes a float), None only where the type allows it, the declared ``bounds``
    and ``choices``. The error is one line naming the key, e.g. ``track.search.penalty_k must be
    in [0, inf), got -1``."""
    for f in dataclasses.fields(obj):
        value, key = getattr(obj, f.name), f"{where}.{f.name}"
        tp, nullable = _optional(_hints(type(obj))[f.name])
        null = " or null" if nullable else ""
        if value is None:
            if not nullable:
                raise TdaError(f"{key} must be {_kind(tp)}, got None")
            continue
        if dataclasses.is_dataclass(tp):
            if not isinstance(value, tp):
                raise TdaError(f"{key} must be a {tp.__name__}, got {value!r}")
            continue
        if tp in (float, int):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or (
                    tp is int and not float(value).is_integer()):
                raise TdaError(f"{key} must be {_kind(tp)}{null}, got {value!r}")
            value = tp(value)
            object.__setattr__(obj, f.name, value)
        elif tp is bool and not isinstance(value, bool):
            raise TdaError(f"{key} must be true or false{null}, got {value!r}")
        elif tp is str and not isinstance(value, str):
            raise TdaError(f"{key} must be a string{null}, got {value!r}")
        choices, bounds = f.metadata.get("choices"), f.metadata.get("bounds")
        if choices is not None and value not in choices:
            raise TdaError(f"{key} must be {' or '.join(repr(c) for c in choices)}{null}, got {value!r}")
        if bounds is not None:
            low, high, closed_low, closed_high = _interval(bounds)
            above = value >= low if closed_low else value > low
            below = value <= high if closed_high else value < high
            if not (above and below):  # NaN fails both
                raise TdaError(f"{key} must be in {bounds}{null}, got {value!r}")


def _kind(tp: Any) -> str:
    return {float: "a number", int: "an integer", bool: "true or false", str: "a string"}.get(tp, _type_name(tp))


class _Checked:
    """Config sections whose declared fields :func:`validate` checks on construction."""

    WHERE: ClassVar[str] = ""

    def __post_init__(self):
        validate(self, self.WHERE)


# ----------------------------------------------------------------------------- tracking


@dataclass
class SearchConfig(_Checked):
    """The SiamRPN-family search: the crops, the penalised score and the box update."""

    WHERE: ClassVar[str] = "track.search"

    context_amount: float = setting(0.5, "context around the box in the crops, as a fraction of w + h",
                                    bounds="[0, inf)")
    penalty_k: float = setting(0.0595, "how hard a change of the box's scale or aspect ratio is penalised",
                               bounds="[0, inf)")
    window_influence: float = setting(0.43985, "weight of the cosine window against the penalised score",
                                      bounds="[0, 1]")
    lr: float = setting(0.3148, "the box size's update rate (times the best candidate's penalty and score)",
                        bounds="[0, inf)")
    w2: float = setting(1.0, "weight of the 2-way softmax score", bounds="[0, inf)")
    w3: float = setting(1.0, "weight of the soft-center score", bounds="[0, inf)")
    strict: float = setting(0.5, "keep the initial crop size once the target covers this fraction of the image",
                            bounds="[0, inf)")
    min_size: float = setting(4.0, "smallest box side in pixels (the official code uses 10)", bounds="[0, inf)")
    # the official code mixes the raw logit in; the published weights were tuned with it
    score_mode: str = setting("sigmoid", "sigmoid: the soft-center logit through a sigmoid before mixing; "
                                         "legacy: the raw logit (official)", choices=("sigmoid", "legacy"))
    # "legacy" is what the official TCTrackTracker.init does, so a converted checkpoint given the
    # same box tracks the same; `tdatrack test` then also starts from the ground truth moved by
    # half a pixel, as the official tools/test.py does
    init_center: str = setting("midpoint", "the init box's center: midpoint x + w/2, or legacy x + (w - 1)/2 "
                                           "(official)", choices=("midpoint", "legacy"))


@dataclass
class TemplateUpdateConfig(_Checked):
    """Template update: the features of confident frames' boxes in a running average, correlated
    as an anchored mix with the first template. The first template alone lets the tiny networks
    slide onto passing vehicles and bright pavement at night; the anchor keeps one wrong update
    from taking over (benchmarks/ablation.md)."""

    WHERE: ClassVar[str] = "track.template"

    rate: float | None = setting(None, "running-average rate of the template features (null: the first "
                                       "template only)", bounds="[0, 1]")
    weight: float = setting(0.5, "share of the average in the template correlated: (1 - weight) x first + "
                                 "weight x average", bounds="[0, 1]")
    min_score: float = setting(0.6, "a frame scoring at least this updates the template", bounds="[0, 1]")


@dataclass
class RefineConfig(_Checked):
    """Center refinement of the reported box by a gray template of the target (first box, then
    updated from the refined boxes) matched around the network's box (tracking/refine.py). The
    network's box is placed loosely at night (headlight glow); a template keeps the body. Only
    the reported box moves: the tracker's state keeps the network's."""

    WHERE: ClassVar[str] = "track.refinement"

    move: float | None = setting(None, "fraction of the way the reported center moves to the best match "
                                       "(null: the network's box)", bounds="[0, 1]")
    search: float = setting(0.25, "the match window reaches this fraction of the box's size beyond each side",
                            bounds="(0, inf)")
    template_rate: float = setting(0.05, "update rate of the gray template from the refined boxes",
                                   bounds="[0, 1]")
    min_ncc: float = setting(0.5, "a match counts when its normalized cross-correlation is at least this",
                             bounds="[-1, 1]")


@dataclass
class TrackConfig(_Checked):
    """Online tracking hyper-parameters: the search, and the add-ons on top of it."""

    WHERE: ClassVar[str] = "track"

    search: SearchConfig = section(SearchConfig, "the SiamRPN-family search")
    template: TemplateUpdateConfig = section(TemplateUpdateConfig, "template update")
    refinement: RefineConfig = section(RefineConfig, "center refinement of the reported box")
    # a low score nearly always means a lost target; a high one does not prove it is kept
    lost_score: float = setting(0.4, "under this score `Tracker.update` reports the target lost (OpenCV's "
                                     "ok flag) and `track` draws the box red", bounds="[0, 1]")


# Old flat TrackConfig names → their place now. They load from YAML, `--set` and the constructor
# with a DeprecatedKeyWarning, from stored checkpoints silently, and read as deprecated properties.
_SEARCH = ("context_amount", "penalty_k", "window_influence", "lr", "w2", "w3", "strict", "min_size",
           "score_mode", "init_center")
RENAMED: dict[type, dict[str, str]] = {TrackConfig: {
    **{k: f"search.{k}" for k in _SEARCH},
    "template_rate": "template.rate", "template_weight": "template.weight", "template_min": "template.min_score",
    "refine": "refinement.move", "refine_search": "refinement.search", "refine_rate": "refinement.template_rate",
    "refine_min": "refinement.min_ncc",
}}
ANY = object()  # a removed option inert at every value
# Removed options: (the values that mean "off", the old default, why it went). At an off value the
# key is ignored (a DeprecatedKeyWarning, silent in stored checkpoints); any other is an error.
REMOVED: dict[type, dict[str, tuple[tuple | object, Any, str]]] = {TrackConfig: {
    "ratio_lr": ((None,), None, "off in both shipped models, no gain shown on real footage"),
    "recentre": ((None,), None, "off in both shipped models, no gain shown on real footage"),
    "camera_motion": ((False,), False, "it lost on the real UAV123 clips"),
    "camera_motion_check": (ANY, 0.05, "it only applied with track.camera_motion"),
}}


def _removed(cls: type, key: str, value: Any, where: str) -> str:
    """The note for a removed option at an off value; an error at any other."""
    off, _, why = REMOVED[cls][key]
    if off is not ANY and value not in off:
        raise TdaError(f"{where}.{key} was removed ({why}): {value!r} is no longer supported, only its off value loads")
    return f"{where}.{key} was removed ({why}); ignored"


def _upgrade(cls: type, data: dict, where: str, stored: bool) -> dict:
    """``data`` for ``cls`` with its old keys under their new names and its removed options
    dropped (one level: :func:`from_dict` calls this at each)."""
    renamed, removed = RENAMED.get(cls, {}), REMOVED.get(cls, {})
    if not (renamed.keys() | removed.keys()) & data.keys():
        return data
    out, notes = {k: v for k, v in data.items() if k not in renamed and k not in removed}, []
    for key, value in data.items():
        if key in removed:
            notes.append(_removed(cls, key, value, where))
        elif key in renamed:
            *head, last = renamed[key].split(".")
            node = out
            for part in head:
                if not isinstance(node.get(part, {}), dict):
                    raise TdaError(f"{where}.{part}: expected a mapping, got {node[part]!r}")
                child = dict(node.get(part, {}))  # a copy: the caller's data stays as it was
                node[part] = child
                node = child
            node[last] = value  # the old key wins: it is the later one when a file overrides a base
            notes.append(f"{where}.{key} is deprecated: use {getattr(cls, 'WHERE', where)}.{renamed[key]}")
    if not stored:
        for note in notes:
            warnings.warn(note, DeprecatedKeyWarning, stacklevel=4)
    return out


def upgrade(cls: type, data: dict, where: str = "config", stored: bool = False) -> dict:
    """:func:`_upgrade` through the whole tree of ``cls``. A config layer (a file, a base) is
    upgraded before it is merged with the others, so that a later layer's current key is not
    undone by an earlier layer's old one."""
    if not isinstance(data, dict):
        return data
    out = _upgrade(cls, data, where, stored)
    for f in dataclasses.fields(cls):
        tp = _hints(cls)[f.name]
        if dataclasses.is_dataclass(tp) and isinstance(out.get(f.name), dict):
            out = {**out, f.name: upgrade(tp, out[f.name], f"{where}.{f.name}", stored)}
    return out


def _old_names(cls: type) -> type:
    """``cls(...)`` takes the old flat names for one release (DeprecatedKeyWarning), and each
    reads as a deprecated read-only property."""
    init, renamed, removed = cls.__init__, RENAMED[cls], REMOVED[cls]
    names = {f.name for f in dataclasses.fields(cls)}

    @functools.wraps(init)
    def __init__(self, *args, **kwargs):
        old = {k: kwargs.pop(k) for k in list(kwargs) if k not in names and (k in renamed or k in removed)}
        init(self, *args, **kwargs)
        for key, value in old.items():
            if key in removed:
                warnings.warn(_removed(cls, key, value, cls.WHERE), DeprecatedKeyWarning, stacklevel=2)
                continue
            warnings.warn(f"{cls.__name__}({key}=...) is deprecated: use {cls.WHERE}.{renamed[key]}",
                          DeprecatedKeyWarning, stacklevel=2)
            part, attr = renamed[key].split(".")
            try:
                setattr(self, part, dataclasses.replace(getattr(self, part), **{attr: value}))
            except TdaError as exc:
                raise TdaError(f"{exc} (given as {key})") from None

    def alias(key: str, path: str) -> property:
        def get(self):
            warnings.warn(f"{cls.__name__}.{key} is deprecated: read {cls.__name__}.{path}", DeprecationWarning,
                          stacklevel=2)
            return functools.reduce(getattr, path.split("."), self)
        return property(get, doc=f"Deprecated: {path}.")

    def gone(key: str, default: Any) -> property:
        def get(self):
            warnings.warn(f"{cls.__name__}.{key} was removed ({removed[key][2]})", DeprecationWarning, stacklevel=2)
            return default
        return property(get, doc="Removed; reads as it was off.")

    cls.__init__ = __init__
    for key, path in renamed.items():
        setattr(cls, key, alias(key, path))
    for key, (_, default, _) in removed.items():
        setattr(cls, key, gone(key, default))
    return cls


_old_names(TrackConfig)


def canonical_key(cls: type, key: str, where: str) -> str:
    """A dotted key under ``cls`` by its current name: an old name mapped (DeprecatedKeyWarning),
    a removed option an error."""
    first, _, rest = key.partition(".")
    if first in REMOVED.get(cls, {}):
        raise TdaError(f"{where}: {cls.WHERE}.{first} was removed ({REMOVED[cls][first][2]})")
    if first in RENAMED.get(cls, {}) and not rest:
        new = RENAMED[cls][first]
        warnings.warn(f"{where}: {cls.WHERE}.{first} is deprecated: use {cls.WHERE}.{new}", DeprecatedKeyWarning,
                      stacklevel=2)
        return new
    return key


def leaves(cls: type, prefix: str = "") -> dict[str, Any]:
    """Every setting under the dataclass ``cls``: {dotted name: type}."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        tp = _hints(cls)[f.name]
        out.update(leaves(tp, f"{prefix}{f.name}.") if dataclasses.is_dataclass(tp) else {prefix + f.name: tp})
    return out


@dataclass
class TrackerConfig:
    """What a checkpoint records: the network and how to track with it."""

    model: ModelConfig = field(default_factory=ModelConfig)
    track: TrackConfig = field(default_factory=TrackConfig)


# ----------------------------------------------------------------------------- generic machinery


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _coerce(value: Any, tp: Any, where: str, stored: bool = False) -> Any:
    """Check/convert one YAML value to the dataclass field type."""
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise TdaError(f"{where}: expected a mapping, got {type(value).__name__}")
        return from_dict(tp, value, where, stored=stored)
    if origin is tuple or origin is list:
        if not isinstance(value, (list, tuple)):
            raise TdaError(f"{where}: expected a list, got {value!r}")
        args = typing.get_args(tp)
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(args) != len(value):
                raise TdaError(f"{where}: expected {len(args)} values, got {len(value)}")
            return tuple(_coerce(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
        inner = args[0] if args else Any
        seq = [_coerce(v, inner, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(seq) if origin is tuple else seq
    if origin is typing.Union or origin is types.UnionType:
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _coerce(value, a, where, stored)
            except TdaError as exc:
                errors.append(str(exc))
        raise TdaError(errors[0] if errors else f"{where}: bad value {value!r}")
    if tp is Any:
        return value
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise TdaError(f"{where}: expected true/false, got {value!r}")
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise TdaError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise TdaError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise TdaError(f"{where}: expected a string, got {value!r}")
        return value
    if isinstance(tp, type) and not isinstance(value, tp):
        raise TdaError(f"{where}: expected {_type_name(tp)}, got {value!r}")
    return value


def from_dict(cls: type, data: dict, where: str = "config", *, stored: bool = False):
    """Build dataclass ``cls`` from ``data``; unknown keys are errors.

    Old key names load under their new ones, removed options at their off value are ignored,
    each with a :class:`DeprecatedKeyWarning`; ``stored``: ``data`` was written by tdatrack (a
    checkpoint, an export), whose old keys load silently."""
    data = _upgrade(cls, data, where, stored)
    hints = _hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        known = list(leaves(cls))
        known = known if len(known) <= 40 else sorted(names)
        raise TdaError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(known)})")
    kwargs = {k: _coerce(v, hints[k], f"{where}.{k}", stored) for k, v in data.items()}
    try:
        return cls(**kwargs)
    except TypeError as exc:  # pragma: no cover - defensive
        raise TdaError(f"{where}: {exc}") from None


def to_dict(obj) -> dict:
    """Plain-Python (YAML/JSON-safe) form of a config dataclass."""

    def conv(v):
        if dataclasses.is_dataclass(v):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, tuple):
            return [conv(x) for x in v]
        if isinstance(v, list):
            return [conv(x) for x in v]
        return v

    return conv(obj)


def parse_override(text: str, what: str = "override") -> tuple[list[str], Any]:
    """``a.b=value`` → (["a", "b"], value), the value parsed as YAML: the one ``key=value``
    parser (config files' overrides, `--set`). ``what`` names the argument in errors."""
    if "=" not in text:
        raise TdaError(f"{what} {text!r}: expected key=value")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key:
        raise TdaError(f"{what} {text!r}: empty key")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    return key.split("."), value


def _set_path(data: dict, path: list[str], value: Any, text: str) -> None:
    """``data`` at the dotted ``path`` set to ``value`` (sections made as needed)."""
    node: Any = data
    for i, part in enumerate(path):
        last = i == len(path) - 1
        if isinstance(node, list):  # list items by index: data.source.0.root=...
            if not part.isdigit() or int(part) >= len(node):
                raise TdaError(f"override {text!r}: no item {part!r} in that list")
            if last:
                node[int(part)] = value
            else:
                node = node[int(part)]
        elif isinstance(node, dict):
            if last:
                node[part] = value
            else:
                node = node.setdefault(part, {})
        else:
            raise TdaError(f"override {text!r}: {path[i - 1]!r} is not a section")


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    for text in overrides:
        path, value = parse_override(text)
        _set_path(data, path, value, text)
    return data


def override(cfg: Any, overrides: dict[str, Any], where: str | None = None) -> Any:
    """``cfg`` (a config dataclass) with ``{dotted key: value}`` overrides applied as a YAML
    file's keys are: old names mapped, values coerced and checked, unknown keys errors. A
    mapping updates a section: ``{"search": {"lr": 0.2}}`` is ``{"search.lr": 0.2}``."""
    if not overrides:
        return cfg
    data = to_dict(cfg)
    for key, value in overrides.items():
        if isinstance(value, dict):
            value = merge(functools.reduce(lambda d, k: d.get(k, {}) if isinstance(d, dict) else {},
                                           key.split("."), data), value)
        _set_path(data, key.split("."), value, f"{key}={value!r}")
    return from_dict(type(cfg), data, where or getattr(cfg, "WHERE", "config"))


def to_yaml(obj: Any, comments: bool = True) -> str:
    """YAML of a config dataclass, each declared setting with its purpose as a comment."""
    lines: list[str] = []

    def emit(node: Any, indent: str) -> None:
        for f in dataclasses.fields(node):
            value, doc = getattr(node, f.name), f.metadata.get("doc") if comments else None
            note = f"  # {doc}" if doc else ""
            if dataclasses.is_dataclass(value):
                lines.append(f"{indent}{f.name}:{note}")
                emit(value, indent + "  ")
                continue
            text = yaml.safe_dump({f.name: to_dict(value)}, default_flow_style=True, sort_keys=False,
                                  width=1 << 30).strip()[1:-1]  # {key: value} without the braces
            lines.append(f"{indent}{text}{note}")

    emit(obj, "")
    return "\n".join(lines) + "\n"


def yaml_section(name: str, text: str) -> str:
    """``text`` (YAML lines, :func:`to_yaml`'s) as the section ``name:``."""
    return f"{name}:\n" + "".join(f"  {line}\n" for line in text.splitlines())


def read_yaml(path: str | Path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise TdaError(f"config file not found: {path}")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f" line {mark.line + 1}" if mark is not None else ""
        raise TdaError(f"{path}:{line} invalid YAML") from None
    if not isinstance(data, dict):
        raise TdaError(f"{path}: the top level must be a mapping")
    return data


def merge(base: dict, update: dict) -> dict:
    out = dict(base)
    for k, v in update.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = v
    return out


def load(cls: type, path: str | Path | None = None, overrides: list[str] | None = None,
         base: dict | None = None):
    """Load config dataclass ``cls``: defaults ← ``base`` ← YAML file ← overrides."""
    data: dict = upgrade(cls, dict(base or {}))
    where = "config"
    if path is not None:
        where = str(path)
        data = merge(data, upgrade(cls, read_yaml(path), where))
    data = apply_overrides(data, list(overrides or []))
    return from_dict(cls, data, where)
