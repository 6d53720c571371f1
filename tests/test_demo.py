"""The shipped models and `tdatrack demo`, the README's first command."""

import json

import numpy as np
import pytest
import torch

from tdatrack.cli import main
from tdatrack.data.synth import Scene
from tdatrack.evaluation.metrics import per_frame
from tdatrack.models.checkpoint import load_checkpoint
from tdatrack.models.network import TCTrackNet
from tdatrack.models.zoo import DEFAULT_TCTRACK, resolve_checkpoint, shipped_models
from tdatrack.tracking.tracker import Tracker


def _day_clip(frames=20):
    scene = Scene(1, frames=frames, size=(320, 180))
    return [scene.render(t, ("day",)) for t in range(frames)]


def _mean_iou(tracker, clip):
    """Mean IoU over the frames after the first where the target is visible (NaN GT: hidden)."""
    tracker.init(clip[0].images["day"], tuple(clip[0].box))
    boxes = []
    for f in clip[1:]:
        box, score = tracker.track(f.images["day"])
        assert 0 <= score <= 1
        boxes.append(box)
    iou, _ = per_frame(np.array([f.box for f in clip[1:]]), np.array(boxes))
    return float(np.nanmean(iou))


def test_shipped_models_load_by_name():
    models = shipped_models()
    assert {"tda-tiny", "baseline-tiny"} <= set(models)
    # the TCTrack family's default (export, tune); track, test and demo default to tda-nano
    assert resolve_checkpoint(None, default=DEFAULT_TCTRACK) == models["tda-tiny"]
    clip = _day_clip()
    # the same network untrained, with the same tracking values, as the reference
    _, cfg, _ = load_checkpoint(models["tda-tiny"])
    torch.manual_seed(0)
    untrained = _mean_iou(Tracker(TCTrackNet(cfg.model).eval(), cfg.track, device="cpu"), clip)
    for name in ("tda-tiny", "baseline-tiny"):
        assert models[name].stat().st_size < 8 * 2 ** 20  # small enough to ship in the wheel
        # a 20-frame synthetic day clip (a 18 x 14 px car): mean IoU 0.83 for both shipped
        # models, 0.25 untrained (0.24-0.38 over five initialisations)
        trained = _mean_iou(Tracker.from_checkpoint(name, device="cpu"), clip)
        assert trained > 0.6 and trained > untrained + 0.3, (name, trained, untrained)


def test_demo_writes_video_plots_and_scores(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--frames", "30", "--size", "320x180"]) == 0
    printed = capsys.readouterr().out
    assert all(n in printed for n in ("tda-nano", "baseline-nano", "nanotrack", "CSRT"))
    scores = json.loads((out / "scores.json").read_text())
    assert set(scores["trackers"]) == {"tda-nano", "baseline-nano", "nanotrack", "CSRT", "KCF"}
    # each reported success is the textbook one-pass AUC of the boxes the demo wrote: the mean over
    # the 21 thresholds 0, 0.05 ... 1 of the share of frames whose IoU exceeds it, a frame with an
    # invalid GT (w or h not positive) failing at every threshold, as the vision4robotics toolkit has it
    (seq,) = [p.stem for p in (out / "clip" / "anno").glob("*.txt")]
    gt = np.loadtxt(out / "clip" / "anno" / f"{seq}.txt", delimiter=",").reshape(-1, 4)
    valid = np.isfinite(gt).all(1) & (gt[:, 2] > 0) & (gt[:, 3] > 0)
    for name, r in scores["trackers"].items():
        res = np.loadtxt(out / "results" / name / f"{seq}.txt", delimiter=",").reshape(-1, 4)
        assert res.shape == gt.shape
        iou = np.full(len(gt), -1.0)
        g, b = gt[valid], res[valid]
        iw = np.clip(np.minimum(g[:, 0] + g[:, 2], b[:, 0] + b[:, 2]) - np.maximum(g[:, 0], b[:, 0]), 0, None)
        ih = np.clip(np.minimum(g[:, 1] + g[:, 3], b[:, 1] + b[:, 3]) - np.maximum(g[:, 1], b[:, 1]), 0, None)
        inter = iw * ih
        iou[valid] = np.clip(inter / (g[:, 2] * g[:, 3] + b[:, 2] * b[:, 3] - inter), 0, 1)
        want = np.mean([(iou > t).mean() for t in np.arange(0, 1.05, 0.05)])
        assert r["success"] == pytest.approx(want, abs=1e-12), name
    # the shipped models follow the target through the clip (a lost target scores near 0)
    for name in ("tda-nano", "nanotrack"):
        assert scores["trackers"][name]["success"] > 0.4, (name, scores["trackers"][name])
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
