"""The tracking config: nested typed sections, each setting's allowed values declared with it
and checked by one validator; the old flat names loading (YAML, --set, checkpoints,
constructor, attribute reads); removed add-ons; --set through the config loader; the
shipped models' YAML beside their weights."""

import dataclasses
import hashlib
import json
import re
import sys
import warnings
from pathlib import Path

import pytest
import yaml

from tdatrack import config as C
from tdatrack.config import (DeprecatedKeyWarning, RefineConfig, SearchConfig, TemplateUpdateConfig, TrackConfig,
                             TrackerConfig, from_dict, load, to_dict, to_yaml)
from tdatrack.errors import TdaError
from tdatrack.models.checkpoint import load_checkpoint, official_config
from tdatrack.models.zoo import shipped_models

ROOT = Path(__file__).resolve().parent.parent

# the flat config the shipped checkpoints store (earlier versions), at tda-tiny's values
FLAT = {"context_amount": 0.5, "penalty_k": 0.6, "window_influence": 0.3, "lr": 0.1, "ratio_lr": None, "w2": 1.0,
        "w3": 1.0, "strict": 0.5, "min_size": 4.0, "score_mode": "sigmoid", "camera_motion": False,
        "camera_motion_check": 0.05, "lost_score": 0.4, "recentre": None, "refine": 0.5, "refine_search": 0.25,
        "refine_rate": 0.05, "refine_min": 0.5, "template_rate": 0.05, "template_weight": 0.3, "template_min": 0.6}
NESTED = TrackConfig(search=SearchConfig(penalty_k=0.6, window_influence=0.3, lr=0.1),
                     template=TemplateUpdateConfig(rate=0.05, weight=0.3),
                     refinement=RefineConfig(move=0.5))


def _sections():
    return [SearchConfig, TemplateUpdateConfig, RefineConfig, TrackConfig]


def test_the_defaults_are_the_flat_configs():
    """Nesting moved the settings, not their defaults."""
    t = TrackConfig()
    assert to_dict(t) == {
        "search": {"context_amount": 0.5, "penalty_k": 0.0595, "window_influence": 0.43985, "lr": 0.3148, "w2": 1.0,
                   "w3": 1.0, "strict": 0.5, "min_size": 4.0, "score_mode": "sigmoid", "init_center": "midpoint"},
        "template": {"rate": None, "weight": 0.5, "min_score": 0.6},
        "refinement": {"move": None, "search": 0.25, "template_rate": 0.05, "min_ncc": 0.5},
        "lost_score": 0.4}


@pytest.mark.parametrize("cls", _sections())
def test_every_setting_says_what_it_is_for_and_numbers_declare_their_range(cls):
    for f in dataclasses.fields(cls):
        assert f.metadata.get("doc") and "\n" not in f.metadata["doc"], f.name
        tp = C._optional(C._hints(cls)[f.name])[0]
        if tp is float:
            assert re.fullmatch(r"[\[(]-?[\d.]+, (-?[\d.]+|inf)[\])]", f.metadata["bounds"]), f.name
        if tp is str:
            assert f.metadata["choices"], f.name


@pytest.mark.parametrize("make, message", [
    (lambda: SearchConfig(penalty_k=-1), "track.search.penalty_k must be in [0, inf), got -1.0"),
    (lambda: SearchConfig(window_influence=2), "track.search.window_influence must be in [0, 1], got 2.0"),
    (lambda: SearchConfig(lr=None), "track.search.lr must be a number, got None"),
    (lambda: SearchConfig(lr="fast"), "track.search.lr must be a number, got 'fast'"),
    (lambda: SearchConfig(lr=True), "track.search.lr must be a number, got True"),
    (lambda: SearchConfig(score_mode="raw"), "track.search.score_mode must be 'sigmoid' or 'legacy', got 'raw'"),
    (lambda: TemplateUpdateConfig(rate=1.5), "track.template.rate must be in [0, 1] or null, got 1.5"),
    (lambda: TemplateUpdateConfig(rate="x"), "track.template.rate must be a number or null, got 'x'"),
    (lambda: RefineConfig(search=0), "track.refinement.search must be in (0, inf), got 0.0"),
    (lambda: RefineConfig(min_ncc=-2), "track.refinement.min_ncc must be in [-1, 1], got -2.0"),
    (lambda: RefineConfig(move=float("nan")), "track.refinement.move must be in [0, 1] or null, got nan"),
    (lambda: TrackConfig(lost_score=1.5), "track.lost_score must be in [0, 1], got 1.5"),
    (lambda: TrackConfig(search={"lr": 1}), "track.search must be a SearchConfig, got {'lr': 1}"),
])
def test_one_validator_one_line_naming_the_key(make, message):
    with pytest.raises(TdaError) as err:
        make()
    assert str(err.value) == message


def test_numbers_become_floats_and_none_only_where_allowed():
    s = SearchConfig(penalty_k=1, min_size=10)
    assert type(s.penalty_k) is float and s.min_size == 10.0
    assert TemplateUpdateConfig(rate=0).rate == 0.0 and TemplateUpdateConfig().rate is None
    assert RefineConfig(move=None).move is None


def test_a_stored_flat_config_loads_silently_as_the_nested_one():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = from_dict(TrackerConfig, {"track": FLAT}, "ck", stored=True).track
    assert got == NESTED


def test_flat_yaml_keys_load_with_a_deprecation_warning(tmp_path):
    path = tmp_path / "old.yaml"
    path.write_text(yaml.safe_dump({"track": FLAT}))
    with pytest.warns(DeprecatedKeyWarning, match=r"track\.penalty_k is deprecated: use .*track\.search\.penalty_k"):
        got = load(TrackerConfig, path).track
    assert got == NESTED
    # an override under the current name beats the file's old key (the file is upgraded first)
    with pytest.warns(DeprecatedKeyWarning):
        assert load(TrackerConfig, path, overrides=["track.search.penalty_k=0.9"]).track.search.penalty_k == 0.9
    # a flat key over a nested base: the later (flat) one wins, the rest of its section stays
    with pytest.warns(DeprecatedKeyWarning):
        got = load(TrackerConfig, base={"track": to_dict(NESTED)}, overrides=["track.lr=0.2"]).track
    assert got == dataclasses.replace(NESTED, search=dataclasses.replace(NESTED.search, lr=0.2))


@pytest.mark.parametrize("key, off", [("ratio_lr", None), ("recentre", None), ("camera_motion", False),
                                      ("camera_motion_check", 0.05), ("camera_motion_check", None)])
def test_removed_options_at_their_off_value_are_ignored(key, off):
    with pytest.warns(DeprecatedKeyWarning, match=f"track.{key} was removed"):
        assert from_dict(TrackConfig, {key: off}, "track") == TrackConfig()
    with pytest.warns(DeprecatedKeyWarning, match="was removed"):
        assert TrackConfig(**{key: off}) == TrackConfig()


@pytest.mark.parametrize("key, value", [("ratio_lr", 0.0), ("recentre", 1.0), ("camera_motion", True)])
def test_removed_options_set_on_are_one_line_errors(key, value):
    for make in (lambda: from_dict(TrackerConfig, {"track": {key: value}}, "c", stored=True),
                 lambda: from_dict(TrackConfig, {key: value}, "track"),
                 lambda: TrackConfig(**{key: value})):
        with pytest.raises(TdaError, match=rf"track\.{key} was removed \(.*\): .* is no longer supported") as err:
            make()
        assert "\n" not in str(err.value)


def test_the_old_constructor_names_and_attribute_reads_still_work():
    with pytest.warns(DeprecatedKeyWarning, match=r"TrackConfig\(penalty_k=...\) is deprecated"):
        t = TrackConfig(penalty_k=0.6, window_influence=0.3, lr=0.1, refine=0.5, template_rate=0.05,
                        template_weight=0.3)
    assert t == NESTED
    with pytest.warns(DeprecationWarning, match=r"TrackConfig\.penalty_k is deprecated: read TrackConfig\.search"):
        assert t.penalty_k == 0.6
    with pytest.warns(DeprecationWarning):
        assert (t.refine, t.refine_rate, t.template_min, t.score_mode) == (0.5, 0.05, 0.6, "sigmoid")
    with pytest.warns(DeprecationWarning, match="was removed"):
        assert t.ratio_lr is None and t.camera_motion is False and t.recentre is None
    with pytest.raises(AttributeError):  # read-only
        t.penalty_k = 1.0
    # dataclasses.replace with an old name (train/engine's legacy switches)
    with pytest.warns(DeprecatedKeyWarning):
        assert dataclasses.replace(t, score_mode="legacy").search.score_mode == "legacy"
    # a bad value given under the old name says both names
    with pytest.warns(DeprecatedKeyWarning):
        with pytest.raises(TdaError, match=r"refinement\.search .*given as refine_search"):
            TrackConfig(refine_search=0)
    with pytest.raises(TypeError):
        TrackConfig(no_such_setting=1)


def test_set_goes_through_the_config_loader(tmp_path):
    """`--set` and a YAML file: one parser, one loader, the same result and the same errors."""
    from tdatrack.cli.common import parse_sets
    from tdatrack.tracking.tracker import _override

    sets = ["track.search.penalty_k=0.2", "template.rate=0.1", "refinement.move=null", "lost_score=1"]
    got = _override(NESTED, parse_sets(sets))
    path = tmp_path / "c.yaml"
    path.write_text("track:\n  search: {penalty_k: 0.2}\n  template: {rate: 0.1}\n  refinement: {move: null}\n"
                    "  lost_score: 1\n")
    assert got == load(TrackerConfig, path, base={"track": to_dict(NESTED)}).track
    assert got.lost_score == 1.0 and type(got.lost_score) is float
    # a section's mapping updates it (the keyword form of Tracker.from_checkpoint(..., search={...}))
    assert _override(NESTED, {"search": {"penalty_k": 0.2}}) == _override(NESTED, {"search.penalty_k": 0.2})
    assert _override(NESTED, parse_sets(["search={penalty_k: 0.2}"])).search.lr == NESTED.search.lr
    with pytest.warns(DeprecatedKeyWarning, match="track.penalty_k is deprecated"):
        assert _override(NESTED, parse_sets(["penalty_k=0.2"])).search.penalty_k == 0.2
    with pytest.warns(DeprecatedKeyWarning, match="was removed"):
        assert _override(NESTED, parse_sets(["camera_motion=false"])) == NESTED
    for item, needle in (("penalty=1", "track: unknown key 'penalty' (known: search.context_amount"),
                         ("search.lr=fast", "track.search.lr: expected a number, got 'fast'"),
                         ("search.lr=-1", "track.search.lr must be in [0, inf), got -1.0"),
                         ("ratio_lr=0.5", "track.ratio_lr was removed"), ("lr", "--set 'lr': expected key=value")):
        with pytest.raises(TdaError) as err:
            _override(NESTED, parse_sets([item]))
        assert needle in str(err.value) and "\n" not in str(err.value)


def test_the_cli_shows_an_old_key_warning(tmp_path):
    """A DeprecationWarning is hidden by default; the CLI shows the old-key ones."""
    import subprocess

    import cv2
    import numpy as np

    from helpers import random_net, tiny_config
    from tdatrack.models.checkpoint import save_checkpoint

    cfg = TrackerConfig(model=tiny_config())
    ck = save_checkpoint(tmp_path / "m.pt", random_net(cfg.model).state_dict(), cfg)
    frames = tmp_path / "frames"
    frames.mkdir()
    for i in range(2):
        cv2.imwrite(str(frames / f"{i:04d}.png"), np.full((64, 80, 3), 40 + 60 * i, np.uint8))
    code = ("import sys; from tdatrack.cli import main; sys.exit(main(['track', '--checkpoint', sys.argv[1], "
            "'--frames', sys.argv[2], '--init', '30,20,16,16', '--set', 'lr=0.2']))")
    done = subprocess.run([sys.executable, "-c", code, str(ck), str(frames)], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert "DeprecatedKeyWarning: track.lr is deprecated: use track.search.lr" in done.stderr


def test_yaml_of_a_config_loads_back_to_it():
    for cfg in (TrackerConfig(), official_config(), TrackerConfig(track=NESTED)):
        text = to_yaml(cfg)
        assert "# the SiamRPN-family search" in text
        assert from_dict(TrackerConfig, yaml.safe_load(text)) == cfg
        assert from_dict(TrackerConfig, yaml.safe_load(to_yaml(cfg, comments=False))) == cfg


def test_the_official_config_is_nested():
    t = official_config().track
    assert (t.search.score_mode, t.search.min_size, t.search.init_center) == ("legacy", 10.0, "legacy")
    assert official_config(**{"search.lr": 0.2}).track.search.lr == 0.2


# ------------------------------------------------------------------ the shipped models' YAML


def _writer():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import write_weights_yaml

    return write_weights_yaml


@pytest.mark.parametrize("name", ["tda-tiny", "baseline-tiny"])
def test_the_yaml_beside_the_weights_is_what_the_checkpoint_holds(name):
    """(The NanoTrack family's YAML: tests/test_shipped_nano.py.)"""
    path = shipped_models()[name]
    target = path.with_suffix(".yaml")
    assert target.read_text() == _writer().render(name), "run python benchmarks/write_weights_yaml.py"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        from_yaml = from_dict(TrackerConfig, C.read_yaml(target), str(target))
    assert from_yaml == load_checkpoint(path)[1]


def test_the_shipped_weights_are_the_published_files():
    """The checkpoints themselves did not change: their sha256 are the ones the README lists."""
    text = (ROOT / "src" / "tdatrack" / "weights" / "README.md").read_text()
    listed = dict(re.findall(r"([\w-]+\.(?:pt|safetensors)) `([0-9a-f]{64})`", text))
    assert set(listed) == {p.name for p in shipped_models().values()}
    for name, digest in listed.items():
        assert hashlib.sha256((ROOT / "src" / "tdatrack" / "weights" / name).read_bytes()).hexdigest() == digest


def test_tune_takes_the_nested_names_and_maps_the_old_ones():
    from tdatrack.evaluation.tune import OPTIONAL, TUNABLE, parse_space

    assert {"search.penalty_k", "search.lr", "template.rate", "refinement.move", "lost_score"} <= set(TUNABLE)
    assert set(OPTIONAL) == {"template.rate", "refinement.move"}
    assert parse_space(["track.search.lr=0.1,0.2"])[0].name == "search.lr"
    with pytest.warns(DeprecatedKeyWarning, match="use track.search.penalty_k"):
        assert parse_space(["penalty_k=0.1"])[0].name == "search.penalty_k"
    with pytest.raises(TdaError, match="camera_motion was removed"):
        parse_space(["camera_motion=0,1"])
    assert json.dumps(sorted(TUNABLE))  # plain names: they key trials.csv
