"""The shipped models and `tdatrack demo`, the README's first command."""

import json

import numpy as np
import pytest

from tdatrack.cli import main
from tdatrack.mining.detectors import box_iou
from tdatrack.models.zoo import resolve_checkpoint, shipped_models
from tdatrack.tracking.tracker import Tracker


def _still_scene():
    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:180, 0:320]
    img = np.dstack([60 + 40 * np.sin(xx / 23.0) + 30 * np.cos(yy / 17.0)] * 3).astype(np.uint8)
    img[75:105, 145:175] = rng.integers(0, 255, (30, 30, 3)).astype(np.uint8)
    return img


def _iou(a, b):
    return float(box_iou(np.array([[a[0], a[1], a[0] + a[2], a[1] + a[3]]]),
                         np.array([[b[0], b[1], b[0] + b[2], b[1] + b[3]]]))[0, 0])


def test_shipped_models_load_by_name():
    models = shipped_models()
    assert {"tda-tiny", "baseline-tiny"} <= set(models)
    assert resolve_checkpoint(None) == models["tda-tiny"]  # the default of track and test
    for name in ("tda-tiny", "baseline-tiny"):
        assert models[name].stat().st_size < 8 * 2 ** 20  # small enough to ship in the wheel
        tracker = Tracker.from_checkpoint(name, device="cpu")
        img = _still_scene()
        tracker.init(img, (145, 75, 30, 30))
        for _ in range(5):
            box, score = tracker.track(img)
        # a still textured patch on a textured background: the trained model stays on it
        # (these tiny models are coarse: IoU 0.64 / 0.52 after 5 frames; an untrained one drifts off)
        assert _iou(box, (145, 75, 30, 30)) > 0.4, box
        assert 0 <= score <= 1


def test_demo_writes_video_plots_and_scores(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--frames", "30", "--size", "320x180"]) == 0
    printed = capsys.readouterr().out
    assert "tda-tiny" in printed and "baseline-tiny" in printed and "CSRT" in printed
    scores = json.loads((out / "scores.json").read_text())
    assert set(scores["trackers"]) == {"tda-tiny", "baseline-tiny", "CSRT", "KCF"}
    for r in scores["trackers"].values():
        assert 0 <= r["success"] <= 1
    assert (out / "demo.mp4").stat().st_size > 10_000
    assert any((out / "plots").glob("*.png"))


def test_demo_bad_arguments(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path / "d"), "--frames", "3"]) == 2
    assert "--frames" in capsys.readouterr().err
    assert main(["demo", "--out", str(tmp_path / "d"), "--size", "big"]) == 2
    assert "--size" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["no-such-model"])
def test_unknown_model_name(name, capsys):
    assert main(["demo", "--checkpoint", name, "--out", "unused"]) == 2
    assert "shipped models: " in capsys.readouterr().err
