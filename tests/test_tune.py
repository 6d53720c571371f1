import csv
import json

import numpy as np
import pytest

from helpers import random_net, tiny_config
from tdatrack.cli import main
from tdatrack.config import TrackConfig, TrackerConfig
from tdatrack.errors import TdaError
from tdatrack.evaluation.metrics import evaluate_tracker
from tdatrack.evaluation.tune import candidates, parse_space, trial_id
from tdatrack.models.checkpoint import load_checkpoint, save_checkpoint


def _bench(root, frames=6):
    """One sequence: a bright square drifting right over dark noise."""
    import cv2

    rng = np.random.default_rng(0)
    d = root / "data_seq" / "drift"
    d.mkdir(parents=True)
    lines = []
    for i in range(frames):
        img = rng.integers(0, 30, (120, 160, 3), dtype=np.uint8)
        x = 40 + 3 * i
        img[40:64, x:x + 20] = 200
        cv2.imwrite(str(d / f"{i + 1:06d}.jpg"), img)
        lines.append(f"{x},40,20,24")
    (root / "anno").mkdir()
    (root / "anno" / "drift.txt").write_text("\n".join(lines) + "\n")
    return root


def test_space_parsing_and_candidates():
    dims = parse_space(["penalty_k=0.05,0.1,0.2", "track.lr=0,0.3"])
    assert [d.name for d in dims] == ["penalty_k", "lr"]
    grid = candidates(dims)
    assert len(grid) == 6 and {"penalty_k": 0.1, "lr": 0.3} in grid
    # a range: random draws, reproducible from the seed, inside the range
    dims = parse_space(["window_influence=0.2:0.6", "lr=0.01:1:log"])
    a, b = candidates(dims, 5, seed=3), candidates(dims, 5, seed=3)
    assert a == b and len(a) == 5 and len({trial_id(p) for p in a}) == 5
    assert all(0.2 <= p["window_influence"] <= 0.6 and 0.01 <= p["lr"] <= 1 for p in a)
    assert candidates(dims, 5, seed=4) != a
    # a random subset of a grid never asks for more than the grid holds
    assert len(candidates(parse_space(["lr=0.1,0.2"]), 10)) == 2
    assert trial_id({"lr": 0.1, "penalty_k": 0.2}) == trial_id({"penalty_k": 0.2, "lr": 0.1})


@pytest.mark.parametrize("item, needle", [
    ("foo=1", "'foo' is not a tunable"),
    ("score_mode=1", "not a tunable"),
    ("lr=0.3:0.1", "low < high"),
    ("lr=0:1:log", "log range needs low > 0"),
    ("lr=a,b", "'a' is not a number"),
    ("lr", "expected key="),
])
def test_space_errors_name_the_argument(item, needle):
    with pytest.raises(TdaError, match=needle):
        parse_space([item])


def test_space_needs_distinct_keys_and_trials_for_ranges():
    with pytest.raises(TdaError, match="twice"):
        parse_space(["lr=0.1", "lr=0.2"])
    with pytest.raises(TdaError, match="--trials"):
        candidates(parse_space(["lr=0.1:0.2"]))


def test_tune_runs_ranks_resumes_and_saves(tmp_path, capsys):
    root = _bench(tmp_path / "bench")
    cfg = TrackerConfig(model=tiny_config(), track=TrackConfig(lr=0.3, penalty_k=0.06))
    ck = save_checkpoint(tmp_path / "tiny.pt", random_net(cfg.model).state_dict(), cfg)
    out = tmp_path / "tune"
    args = ["tune", "--checkpoint", str(ck), "--root", str(root), "--out", str(out),
            "--space", "lr=0,0.9", "--space", "penalty_k=0.06", "--save", str(tmp_path / "tuned.pt")]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "3 trials" in text and "best: " in text

    rows = list(csv.DictReader(open(out / "trials.csv")))
    assert len(rows) == 3  # the checkpoint's own lr=0.3 first, then the grid
    by_lr = {float(json.loads(r["params"])["lr"]): r for r in rows}
    assert set(by_lr) == {0.0, 0.3, 0.9}
    gt = np.loadtxt(root / "anno" / "drift.txt", delimiter=",")
    for lr, row in by_lr.items():
        boxes = np.loadtxt(out / "trials" / row["id"] / "drift.txt", delimiter=",")
        # each trial's score is what `eval` gives its result file
        ref = evaluate_tracker("x", [gt], [boxes]).success()
        assert float(row["success"]) == pytest.approx(ref, abs=1e-6)
        if lr == 0.0:  # the override reached the tracker: a zero box learning rate keeps the init size
            assert np.allclose(boxes[:, 2:], gt[0, 2:])
    assert not np.allclose(np.loadtxt(out / "trials" / by_lr[0.9]["id"] / "drift.txt", delimiter=",")[1:, 2:],
                           gt[0, 2:])

    # the saved copy carries the best values, and only those differ
    best = min(rows, key=lambda r: (-float(r["success"]), r["id"]))  # the ranking's tie-break
    state, tuned, meta = load_checkpoint(tmp_path / "tuned.pt")
    assert tuned.track.lr == pytest.approx(float(json.loads(best["params"])["lr"]))
    assert tuned.track.window_influence == cfg.track.window_influence
    assert meta["tuned"]["metric"] == "success"

    # a rerun finds every trial done and runs nothing
    stamp = (out / "trials.csv").stat().st_mtime_ns
    assert main(args[:-2]) == 0
    assert (out / "trials.csv").stat().st_mtime_ns == stamp
    assert "trial 1/" not in capsys.readouterr().out

    # the scores lost but the result files kept (killed between the two): re-scored, not re-tracked
    result = out / "trials" / rows[0]["id"] / "drift.txt"
    stamp = result.stat().st_mtime_ns
    (out / "trials.csv").unlink()
    assert main(args[:-2]) == 0
    assert result.stat().st_mtime_ns == stamp
    again = {r["id"]: r["success"] for r in csv.DictReader(open(out / "trials.csv"))}
    assert again == {r["id"]: r["success"] for r in rows}

    # two worker processes fed from one pool: the same trials, the same boxes
    assert main(args[:-2] + ["--out", str(tmp_path / "tune2"), "--workers", "2"]) == 0
    pooled = {r["id"]: r["success"] for r in csv.DictReader(open(tmp_path / "tune2" / "trials.csv"))}
    assert pooled == again

    # a second, finer search in the same folder ranks together with the first
    capsys.readouterr()
    assert main(args[:7] + ["--space", "lr=0.6"]) == 0
    assert "4 trials" in capsys.readouterr().out
    # the folder belongs to this checkpoint: another one's scores would rank as comparable
    cfg2 = TrackerConfig(model=tiny_config(), track=TrackConfig(lr=0.3, penalty_k=0.06))
    ck2 = save_checkpoint(tmp_path / "other.pt", random_net(cfg2.model, seed=1).state_dict(), cfg2)
    assert main(["tune", "--checkpoint", str(ck2)] + args[3:7] + ["--space", "lr=0.6"]) == 2
    assert "another checkpoint" in capsys.readouterr().err
    # nor another benchmark with the same sequence names and GT (a synth benchmark's other domain)
    import shutil

    shutil.copytree(root, tmp_path / "bench-night")
    assert main(args[:4] + [str(tmp_path / "bench-night")] + args[5:7] + ["--space", "lr=0.6"]) == 2
    assert "other frames" in capsys.readouterr().err


def test_tune_bad_input(tmp_path, capsys):
    assert main(["tune", "--root", str(tmp_path / "none"), "--out", str(tmp_path / "o"), "--space", "lr=0.1"]) == 2
    assert "not found" in capsys.readouterr().err
    root = _bench(tmp_path / "bench", frames=2)
    bad = tmp_path / "o" / "trials.csv"
    bad.parent.mkdir()
    bad.write_text("id,params\nx,notjson\n")
    cfg = TrackerConfig(model=tiny_config())
    ck = save_checkpoint(tmp_path / "tiny.pt", random_net(cfg.model).state_dict(), cfg)
    assert main(["tune", "--checkpoint", str(ck), "--root", str(root), "--out", str(tmp_path / "o"),
                 "--space", "lr=0.1"]) == 2
    err = capsys.readouterr().err
    assert "trials.csv: line 2" in err and "Traceback" not in err


def test_tune_an_optional_parameter(tmp_path, capsys):
    """ratio_lr is None (the official update) unless searched: the checkpoint's own trial keeps the
    name it had before the parameter existed, and a trial that sets it leaves no trace on the next."""
    from tdatrack.evaluation.tune import SWITCHES, TUNABLE, _track

    root = _bench(tmp_path / "bench")
    cfg = TrackerConfig(model=tiny_config(), track=TrackConfig(lr=0.9, penalty_k=0.06))
    ck = save_checkpoint(tmp_path / "tiny.pt", random_net(cfg.model).state_dict(), cfg)
    out = tmp_path / "tune"
    assert main(["tune", "--checkpoint", str(ck), "--root", str(root), "--out", str(out),
                 "--space", "ratio_lr=0"]) == 0
    assert "ratio_lr=official" in capsys.readouterr().out
    rows = {r["id"]: json.loads(r["params"]) for r in csv.DictReader(open(out / "trials.csv"))}
    # the checkpoint's own values: every number it sets (ratio_lr and recentre are unset, None)
    own = {k: float(getattr(cfg.track, k)) for k in TUNABLE if getattr(cfg.track, k) is not None and k not in SWITCHES}
    assert set(rows) == {trial_id(own), trial_id({**own, "ratio_lr": 0.0})}
    boxes = np.loadtxt(out / "trials" / trial_id({**own, "ratio_lr": 0.0}) / "drift.txt", delimiter=",")
    assert np.allclose(boxes[:, 2] / boxes[:, 3], 20 / 24)  # the init box's aspect ratio throughout
    assert not np.allclose(boxes[1:, 2:], boxes[0, 2:])  # while its size follows the regression

    from tdatrack.tracking.tracker import Tracker
    from tdatrack.data.benchmarks import open_benchmark

    trk = Tracker.from_checkpoint(ck, device="cpu")
    seq = open_benchmark(root)[0]
    _track(trk, {**own, "ratio_lr": 0.0}, seq, tmp_path / "a")
    _track(trk, own, seq, tmp_path / "b")
    assert trk.config.ratio_lr is None


def test_tune_a_switch(tmp_path, capsys):
    """camera_motion is searched as 0/1; off is the checkpoint's own trial (not a second one with
    the same values), and --save records the switch as a boolean."""
    from tdatrack.evaluation.tune import SWITCHES, TUNABLE, changed, normalise

    assert "camera_motion" in SWITCHES and "camera_motion" in TUNABLE
    assert parse_space(["camera_motion=false,true,1"])[0].values == (0.0, 1.0)
    with pytest.raises(TdaError, match="on or off"):
        parse_space(["camera_motion=0.5"])
    assert normalise({"lr": 0.1, "camera_motion": 0.0}) == {"lr": 0.1}
    assert changed({"lr": 0.1}, {"lr": 0.1, "camera_motion": 1.0}) == {"camera_motion": 0.0}

    root = _bench(tmp_path / "bench")
    cfg = TrackerConfig(model=tiny_config(), track=TrackConfig(lr=0.9, penalty_k=0.06))
    ck = save_checkpoint(tmp_path / "tiny.pt", random_net(cfg.model).state_dict(), cfg)
    out = tmp_path / "tune"
    assert main(["tune", "--checkpoint", str(ck), "--root", str(root), "--out", str(out),
                 "--space", "camera_motion=0,1", "--save", str(tmp_path / "best.pt")]) == 0
    text = capsys.readouterr().out
    assert "camera_motion=0" in text and "camera_motion=1" in text
    rows = list(csv.DictReader(open(out / "trials.csv")))
    assert len(rows) == 2  # the reference and camera_motion on
    on = next(json.loads(r["params"]) for r in rows if "camera_motion" in json.loads(r["params"]))
    assert on["camera_motion"] == 1.0
    # the camera's check stays at the checkpoint's value (0.05) in every trial, not at None
    assert on["camera_motion_check"] == 0.05
    from tdatrack.evaluation.tune import applied

    assert applied(on)["camera_motion_check"] == 0.05
    saved = load_checkpoint(tmp_path / "best.pt")[1].track
    assert saved.camera_motion_check == 0.05
    ranked = sorted(rows, key=lambda r: (-float(r["success"]), r["id"]))  # tune's ranking
    assert saved.camera_motion is ("camera_motion" in json.loads(ranked[0]["params"]))
