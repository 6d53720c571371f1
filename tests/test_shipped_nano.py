"""The shipped NanoTrack v2 family (issue #41): nanotrack (the base), baseline-nano (its day
baseline) and tda-nano (TDA-Track's adaptation, the default model).

(a) the default of track / test / demo is tda-nano; all three load by name, are small, carry
    NanoTrack's licence and notice, and the licence text ships beside them;
(b) the shipped nanotrack is NanoTrack v2 itself: its tensors are the ONNX files' initialisers
    (with ../shared), its tracker settings cv2.TrackerNano's;
(c) the two trained models changed only what their training says it trained: every other
    tensor is nanotrack's, bit for bit, and the temporal parts moved off their zero start;
(d) they track: a synthetic day clip is followed by all three.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from tdatrack.data.synth import Scene
from tdatrack.evaluation.metrics import per_frame
from tdatrack.models.checkpoint import checkpoint_format
from tdatrack.models.nanotrack import FORMAT as NANOTRACK_FORMAT
from tdatrack.models.nanotrack import LICENSE, NOTICE, read_nanotrack
from tdatrack.models.onnx_import import nanotrack_state_dict
from tdatrack.models.tdanano import FORMAT as TDANANO_FORMAT
from tdatrack.models.tdanano import TDANanoNet, read_tdanano
from tdatrack.models.zoo import WEIGHTS_DIR, resolve_checkpoint, shipped_models
from tdatrack.tracking.factory import tracker_from_checkpoint
from tdatrack.tracking.nano_tracker import NanoTrackConfig

FAMILY = ("tda-nano", "baseline-nano", "nanotrack")


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def test_the_default_is_tda_nano_and_the_family_ships():
    models = shipped_models()
    assert set(FAMILY) <= set(models)
    assert resolve_checkpoint(None) == models["tda-nano"]
    assert checkpoint_format(models["nanotrack"]) == NANOTRACK_FORMAT
    for name in ("tda-nano", "baseline-nano"):
        assert checkpoint_format(models[name]) == TDANANO_FORMAT
    for name in FAMILY:
        path = models[name]
        assert path.suffix == ".safetensors" and path.stat().st_size < 4 * 2 ** 20
        meta = read_nanotrack(path)[2] if name == "nanotrack" else read_tdanano(path)[1]["meta"]
        assert meta["license"] == LICENSE == "Apache-2.0" and meta["notice"] == NOTICE
    licence = (WEIGHTS_DIR / "LICENSE-NanoTrack").read_text()
    assert "Apache License" in licence and "Version 2.0, January 2004" in licence
    assert "4. Redistribution" in licence  # the whole text, not a pointer to it


def test_the_shipped_nanotrack_is_the_onnx_files(shared_dir):
    d = shared_dir / "models" / "nanotrack-v2"
    if not (d / "nanotrack_backbone_sim.onnx").is_file():
        pytest.skip("NanoTrack v2 ONNX files missing from shared/models/nanotrack-v2")
    want = nanotrack_state_dict(d / "nanotrack_backbone_sim.onnx", d / "nanotrack_head_sim.onnx")
    state, config, _ = read_nanotrack(shipped_models()["nanotrack"])
    assert set(state) == set(want)
    for k, v in want.items():
        assert torch.equal(state[k], v), k
    assert NanoTrackConfig.from_dict(config) == NanoTrackConfig()  # cv2.TrackerNano's settings


@pytest.mark.parametrize("name", ["tda-nano", "baseline-nano"])
def test_a_trained_model_changed_only_what_it_trained(name):
    base, _, _ = read_nanotrack(shipped_models()["nanotrack"])
    state, info = read_tdanano(shipped_models()[name])
    training = info["meta"]["training"]
    assert training["da"] == (name == "tda-nano")
    temporal = {n for n, _ in TDANanoNet().named_parameters()} - set(base)
    trained = tuple(training.get("train_only") or ()) if training["train_base"] else ()
    for k, v in base.items():
        if trained and k.startswith(trained):
            continue
        assert torch.equal(state[k], v), f"{name}: {k} differs from nanotrack's but did not train"
    # the zero-initialised read-outs of the temporal parts moved: the model is not its base
    moved = [k for k in temporal if k.endswith(("alpha.weight", "beta.weight", "gate")) and state[k].abs().max() > 0]
    assert moved, f"{name}: its temporal parts are still at their zero start"


def _day_clip(frames=20):
    scene = Scene(1, frames=frames, size=(320, 180))
    return [scene.render(t, ("day",)) for t in range(frames)]


@pytest.mark.parametrize("name", FAMILY)
def test_the_shipped_models_track(name):
    clip = _day_clip()
    tracker = tracker_from_checkpoint(name)
    tracker.init(clip[0].images["day"], tuple(clip[0].box))
    boxes = [tracker.track(f.images["day"])[0] for f in clip[1:]]
    iou, _ = per_frame(np.array([f.box for f in clip[1:]]), np.array(boxes))
    # an 18 x 14 px car over 19 frames; a lost tracker's IoU falls to 0 within a few frames
    assert float(np.nanmean(iou)) > 0.5, (name, float(np.nanmean(iou)))


def test_the_licence_travels_with_the_package():
    """pyproject's package data takes the weights folder whole: the licence file goes with them."""
    text = (Path(__file__).resolve().parent.parent / "pyproject.toml").read_text()
    assert '"weights/*"' in text


def test_the_family_markers_are_the_formats_the_loaders_write():
    from tdatrack.models.checkpoint import NANO_FAMILY

    assert set(NANO_FAMILY) == {NANOTRACK_FORMAT, TDANANO_FORMAT}


@pytest.mark.parametrize("name", ["tda-nano", "nanotrack"])
def test_tctrack_only_commands_name_the_family_in_one_line(name, tmp_path, capsys):
    """ONNX export and tuning take the TCTrack family; a NanoTrack-family model is a one-line
    error pointing to what does take it, and nothing is written."""
    from tdatrack.cli import main

    out = tmp_path / "onnx"
    assert main(["export", "--checkpoint", name, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "load_tracker" in err and "Traceback" not in err, err
    assert ("TDA-Nano" if name == "tda-nano" else "NanoTrack v2") in err
    assert not out.exists()


@pytest.mark.parametrize("name", FAMILY)
def test_the_yaml_beside_the_weights_is_what_the_checkpoint_holds(name):
    import sys

    import yaml

    from tdatrack.models.tdanano import TDANanoConfig

    path = shipped_models()[name]
    target = path.with_suffix(".yaml")
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
    import write_weights_yaml

    assert target.read_text() == write_weights_yaml.render(name), "run python benchmarks/write_weights_yaml.py"
    doc = yaml.safe_load(target.read_text())
    if name == "nanotrack":
        assert set(doc) == {"track"}
        assert NanoTrackConfig.from_dict(doc["track"]) == NanoTrackConfig.from_dict(read_nanotrack(path)[1])
    else:
        info = read_tdanano(path)[1]
        assert set(doc) == {"model", "track"}
        assert TDANanoConfig.from_dict(doc["model"]) == TDANanoConfig.from_dict(info["model"])
        assert NanoTrackConfig.from_dict(doc["track"]) == NanoTrackConfig.from_dict(info["config"])
