import json

import numpy as np

from helpers import random_net, tiny_config
from tdatrack.cli import main
from tdatrack.config import TrackerConfig
from tdatrack.models.checkpoint import save_checkpoint


def test_test_and_eval_over_uav123_mini_with_opencv_peers(shared_dir, tmp_path, capsys):
    root = shared_dir / "data" / "uav123-mini"
    res = tmp_path / "res"
    assert main(["test", "--tracker", "kcf", "--root", str(root), "--out", str(res)]) == 0
    assert main(["test", "--tracker", "nanotrack", "--model-dir", str(shared_dir / "models"),
                 "--root", str(root), "--out", str(res), "--sequence", "wakeboard7"]) == 0
    gt = np.loadtxt(root / "anno" / "boat1.txt", delimiter=",")
    kcf = np.loadtxt(res / "KCF" / "boat1.txt", delimiter=",")
    assert kcf.shape == gt.shape and np.allclose(kcf[0], gt[0])
    assert json.loads((res / "KCF" / "speed.json").read_text())["boat1"] > 0
    # a rerun skips finished sequences
    before = (res / "KCF" / "boat1.txt").stat().st_mtime_ns
    assert main(["test", "--tracker", "kcf", "--root", str(root), "--out", str(res)]) == 0
    assert (res / "KCF" / "boat1.txt").stat().st_mtime_ns == before
    capsys.readouterr()
    out_json = tmp_path / "scores.json"
    assert main(["eval", "--root", str(root), "--results", str(res), "--trackers", "KCF",
                 "--json", str(out_json)]) == 0
    doc = json.loads(out_json.read_text())
    kcf_scores = doc["trackers"]["KCF"]
    assert 0.0 < kcf_scores["success"] < 0.96
    assert set(kcf_scores["per_sequence"]) == {"boat1", "building4", "wakeboard7"}
    # NanoTrack ran one sequence only: eval names the missing file unless told to skip
    code = main(["eval", "--root", str(root), "--results", str(res), "--trackers", "NanoTrack"])
    assert code == 2 and "boat1" in capsys.readouterr().err
    assert main(["eval", "--root", str(root), "--results", str(res), "--trackers", "NanoTrack",
                 "--allow-missing"]) == 0


def test_test_with_a_checkpoint_and_workers(tmp_path, capsys):
    import cv2

    root = tmp_path / "bench"
    rng = np.random.default_rng(0)
    for s in ("a", "b"):
        d = root / "data_seq" / s
        d.mkdir(parents=True)
        lines = []
        for i in range(4):
            img = rng.integers(0, 30, (80, 100, 3), dtype=np.uint8)
            cv2.imwrite(str(d / f"{i + 1:06d}.jpg"), img)
            lines.append(f"{30 + i},20,15,12")
        (root / "anno").mkdir(exist_ok=True)
        (root / "anno" / f"{s}.txt").write_text("\n".join(lines) + "\n")
    cfg = TrackerConfig(model=tiny_config())
    ck = save_checkpoint(tmp_path / "tiny.pt", random_net(cfg.model).state_dict(), cfg)
    res = tmp_path / "res"
    assert main(["test", "--checkpoint", str(ck), "--root", str(root), "--out", str(res), "--workers", "2"]) == 0
    for s in ("a", "b"):
        rows = np.loadtxt(res / "tiny" / f"{s}.txt", delimiter=",")
        assert rows.shape == (4, 4) and list(rows[0]) == [30, 20, 15, 12]
    assert main(["eval", "--root", str(root), "--results", str(res)]) == 0


def test_test_bad_input(tmp_path, capsys):
    code = main(["test", "--tracker", "kcf", "--root", str(tmp_path / "none"), "--out", str(tmp_path / "r")])
    assert code == 2
    code = main(["test", "--tracker", "kcf", "--root", str(tmp_path), "--dataset", "bogus", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and "bogus" in err


def test_a_failing_sequence_stops_a_parallel_run_without_draining_the_queue(tmp_path, capsys):
    import cv2

    root = tmp_path / "bench"
    rng = np.random.default_rng(0)
    names = ["a_broken"] + [f"s{i}" for i in range(8)]
    for s in names:
        d = root / "data_seq" / s
        d.mkdir(parents=True)
        for i in range(40):
            cv2.imwrite(str(d / f"{i + 1:06d}.jpg"), rng.integers(0, 30, (80, 100, 3), dtype=np.uint8))
        (root / "anno").mkdir(exist_ok=True)
        (root / "anno" / f"{s}.txt").write_text("30,20,15,12\n" * 40)
    (root / "data_seq" / "a_broken" / "000002.jpg").write_bytes(b"not a jpeg")
    cfg = TrackerConfig(model=tiny_config())
    ck = save_checkpoint(tmp_path / "tiny.pt", random_net(cfg.model).state_dict(), cfg)
    res = tmp_path / "res"
    code = main(["test", "--checkpoint", str(ck), "--root", str(root), "--out", str(res), "--workers", "2"])
    err = capsys.readouterr().err
    assert code == 2 and "cannot read frame 2 of sequence 'a_broken'" in err and "Traceback" not in err
    # the run stopped at the failure: the sequences still queued were cancelled, not run first
    finished = list((res / "tiny").glob("s*.txt"))
    assert len(finished) < 6


def _num_threads():
    import torch

    return torch.get_num_threads()


def test_threads_reach_the_workers_and_the_in_process_run(tmp_path, monkeypatch):
    """--threads sets each worker's torch threads (whatever --workers is), so the rounding of the
    network's sums, and with it the boxes, can be held fixed across worker counts."""
    import torch

    from tdatrack.evaluation import runner

    with runner.worker_pool(2, torch.set_num_threads, threads=3) as pool:
        assert [f.result() for f in [pool.submit(_num_threads) for _ in range(2)]] == [3, 3]
    with runner.worker_pool(2, torch.set_num_threads) as pool:  # default: the cores shared out
        assert pool.submit(_num_threads).result() == max(1, (__import__("os").cpu_count() or 1) // 2)

    seen = []
    monkeypatch.setattr(runner, "_run_one", lambda tracker, seq, out, rt: seen.append(torch.get_num_threads())
                        or {"name": seq.name, "fps": 1.0})

    class Spec:
        def default_result_name(self):
            return "x"

        def build(self):
            return None

    class Seq:
        name = "a"

    before = torch.get_num_threads()
    runner.run_benchmark(Spec(), [Seq()], tmp_path, workers=1, progress=False, threads=before + 1)
    assert seen == [before + 1] and torch.get_num_threads() == before


def test_run_trackers_returns_the_boxes_each_tracker_wrote(tmp_path):
    """run_trackers: every named tracker over the sequences, the boxes read back from the files
    run_benchmark wrote, and a second call runs nothing again."""
    import cv2

    from tdatrack.data.benchmarks import open_benchmark
    from tdatrack.evaluation.runner import TrackerSpec, run_trackers

    root = tmp_path / "bench"
    d = root / "data_seq" / "a"
    d.mkdir(parents=True)
    lines = []
    for i in range(6):  # a bright square moving 2 px a frame on a dark ground
        img = np.full((90, 120, 3), 20, np.uint8)
        img[30:50, 20 + 2 * i:40 + 2 * i] = 220
        cv2.imwrite(str(d / f"{i + 1:06d}.jpg"), img)
        lines.append(f"{20 + 2 * i},30,20,20")
    (root / "anno").mkdir()
    (root / "anno" / "a.txt").write_text("\n".join(lines) + "\n")
    seqs = open_benchmark(root)
    specs = {"k": TrackerSpec("peer", "kcf"), "c": TrackerSpec("peer", "csrt")}
    boxes = run_trackers(specs, seqs, tmp_path / "res")
    assert set(boxes) == {"k", "c"}
    for name in specs:
        written = np.loadtxt(tmp_path / "res" / name / "a.txt", delimiter=",")
        assert boxes[name]["a"].shape == (6, 4) and np.array_equal(boxes[name]["a"], written)
        assert np.allclose(boxes[name]["a"][0], [20, 30, 20, 20])  # the first frame is the given box
    before = (tmp_path / "res" / "k" / "a.txt").stat().st_mtime_ns
    run_trackers(specs, seqs, tmp_path / "res")
    assert (tmp_path / "res" / "k" / "a.txt").stat().st_mtime_ns == before
