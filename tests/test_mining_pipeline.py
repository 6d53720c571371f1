import json
import shutil

import cv2
import numpy as np
import pytest

from tdatrack.cli import main
from tdatrack.mining.mine import MineOptions, discover_videos, finalize, mine, parse_shard, shard_videos

from mining_helpers import make_video, three_videos, write_detections


@pytest.fixture()
def tiny(tmp_path):
    """Three frame-folder videos with precomputed detections from their GT."""
    return tmp_path, three_videos(tmp_path)


def _run(*args):
    return main(["mine", "--quiet", *map(str, args)])


def _mine_args(root, out, *extra):
    return ["--videos", root / "videos", "--detector", "precomputed", "--detections", root / "dets",
            "--prompt", "car", "--out", out, *extra]


def test_outputs_layout_and_resume(tiny, capsys):
    root, gts = tiny
    out = root / "out"
    assert _run(*_mine_args(root, out)) == 0
    index = json.loads((out / "train.json").read_text())
    assert sorted(index) == ["a", "b", "c"] and sorted(index["a"]) == ["01", "02"]
    frames = index["b"]["01"]
    assert "000000" in frames and len(frames) == 20
    x1, y1, x2, y2 = frames["000005"]
    g = gts["b"][5, 0]
    assert abs(x1 - g[0]) < 1.5 and abs(x2 - (g[0] + g[2])) < 1.5 and abs(y2 - (g[1] + g[3])) < 1.5
    crop = cv2.imread(str(out / "crop511" / "b" / "01" / "000005.00.x.jpg"))
    assert crop.shape == (511, 511, 3)
    # the box sits at the crop center at 127 / s_z (SiamFC context square, spec §5.1): the crop's
    # center patch is the object's texture, resized, and not the background beside it
    x, y, w, h = g
    s_z = np.sqrt((w + (w + h) / 2) * (h + (w + h) / 2))
    pw, ph = int(round(w * 127 / s_z)), int(round(h * 127 / s_z))
    frame = cv2.imread(str(root / "videos" / "b" / "000006.jpg")).astype(float)
    obj = cv2.resize(frame[int(y):int(y + h), int(x):int(x + w)], (pw, ph), interpolation=cv2.INTER_AREA)

    def patch(dx):
        x0, y0 = 255 + dx - pw // 2, 255 - ph // 2
        return crop[y0:y0 + ph, x0:x0 + pw].astype(float)

    def corr(a, b):
        return float(np.corrcoef(a.ravel(), b.ravel())[0, 1])

    assert corr(patch(0), obj) > 0.8 and corr(patch(0), obj) > corr(patch(pw), obj) + 0.4
    n_crops = sum(1 for _ in (out / "crop511").rglob("*.x.jpg"))
    assert n_crops == sum(len(f) for v in index.values() for f in v.values())
    mot = (out / "tracks" / "a.txt").read_text().splitlines()
    f, tid, x, y, w, h, s, *rest = mot[0].split(",")
    assert f == "1" and tid == "1" and rest == ["-1", "-1", "-1"]
    assert (out / "contact" / "a.png").is_file() and cv2.imread(str(out / "contact" / "a.png")) is not None
    report = json.loads((out / "report.json").read_text())
    assert report["videos"] == 3 and report["trajectories"] == 5 and report["objects_per_class"] == {"car": 5}
    assert "Mining report" in (out / "report.md").read_text()
    # a second run resumes: nothing is mined again
    stamp = (out / "parts" / "a.json").stat().st_mtime_ns
    assert _run(*_mine_args(root, out)) == 0
    assert "3 already done" in capsys.readouterr().out
    assert (out / "parts" / "a.json").stat().st_mtime_ns == stamp
    # other options on the same folder: refused, unless --overwrite
    assert _run(*_mine_args(root, out, "--min-length", "5")) == 2
    assert "other options" in capsys.readouterr().err
    assert _run(*_mine_args(root, out, "--min-length", "5", "--overwrite", "--no-crops")) == 0
    assert not (out / "crop511").exists()


def test_shards_merge(tiny):
    root, _ = tiny
    out = root / "out"
    assert _run(*_mine_args(root, out, "--shard", "0/2")) == 0
    assert not (out / "train.json").exists()  # shard 1 is not done
    assert sorted(p.stem for p in (out / "parts").glob("*.json")) == ["a", "c"]
    assert _run("--merge", "--out", out) == 0  # a partial merge says what is missing
    assert json.loads((out / "report.json").read_text())["missing_shards"] == [1]
    (out / "train.json").unlink()
    assert _run(*_mine_args(root, out, "--shard", "1/2")) == 0  # the last shard merges
    assert sorted(json.loads((out / "train.json").read_text())) == ["a", "b", "c"]
    assert json.loads((out / "report.json").read_text())["missing_shards"] == []
    vids = discover_videos([root / "videos"])
    assert [v.name for v in shard_videos(vids, parse_shard("1/2"))] == ["b"]
    for bad in ("2/2", "x", "1/0", "-1/3"):
        with pytest.raises(Exception, match="--shard"):
            parse_shard(bad)


def test_failures_do_not_lose_finished_videos(tiny, capsys):
    root, _ = tiny
    (root / "videos" / "d_empty").mkdir()  # no frames
    (root / "dets" / "d_empty").mkdir()
    (root / "videos" / "b" / "000007.jpg").write_bytes(b"not a jpeg")  # an unreadable frame
    (root / "dets" / "c" / "000003.txt").write_text("1,2,3,4,0.9\n")  # a wrong column count
    out = root / "out"
    assert _run(*_mine_args(root, out)) == 1
    err = capsys.readouterr().err
    assert "cannot read image" in err and "000007.jpg" in err
    assert "000003.txt:1: expected 6 values" in err
    assert "d_empty" in err and "no images" in err
    assert sorted(json.loads((out / "train.json").read_text())) == ["a"]  # the finished one is kept
    report = json.loads((out / "report.json").read_text())
    assert sorted(report["failed_videos"]) == ["b", "c", "d_empty"]
    assert not list((out / "crop511").glob(".*partial"))
    # fixed, a rerun mines only what failed
    shutil.rmtree(root / "videos" / "d_empty")
    shutil.rmtree(root / "dets" / "d_empty")
    (root / "videos" / "b" / "000007.jpg").unlink()
    (root / "dets" / "c" / "000003.txt").unlink()
    assert _run(*_mine_args(root, out)) == 0
    assert sorted(json.loads((out / "train.json").read_text())) == ["a", "b", "c"]
    assert json.loads((out / "report.json").read_text())["failed_videos"] == {}


def test_nothing_found_is_reported_not_nan(tiny):
    root, _ = tiny
    for f in (root / "dets" / "b").glob("*.txt"):
        f.write_text("")
    out = root / "out"
    assert _run(*_mine_args(root, out, "--videos", root / "videos" / "b")) == 0
    assert (out / "tracks" / "b.txt").read_text() == ""
    assert json.loads((out / "train.json").read_text()) == {}
    assert json.loads((out / "report.json").read_text())["empty_videos"] == ["b"]
    assert "Nothing found" in (out / "report.md").read_text()
    assert not (out / "crop511" / "b").exists()


def test_bad_arguments(tiny, capsys):
    root, _ = tiny
    out = root / "out"
    cases = [
        (_mine_args(root, out, "--prompt", "  "), "prompt is empty"),
        (["--videos", root / "nope", "--detector", "precomputed", "--detections", root / "dets", "--out", out],
         "no such file"),
        (["--videos", root / "videos", "--detector", "precomputed", "--out", out], "--detections"),
        (["--videos", root / "videos", "--detector", "yolox", "--out", out], "--weights"),
        (["--videos", root / "videos", "--detector", "precomputed", "--detections", root / "nodir", "--out", out],
         "not found"),
        (_mine_args(root, out, "--shard", "3/2"), "--shard"),
        (["--merge", "--out", root / "empty_out"], "nothing to merge"),
    ]
    for args, msg in cases:
        assert _run(*args) == 2, args
        err = capsys.readouterr().err
        assert msg in err and len(err.strip().splitlines()) == 1, err


def test_video_file_and_workers(tmp_path):
    # a video file (frames named %06d from 1 for precomputed files) mined in a worker process
    frames = tmp_path / "frames"
    gt = make_video(frames, n_frames=15, objects=1, seed=4)
    imgs = [cv2.imread(str(p)) for p in sorted(frames.glob("*.jpg"))]
    vw = cv2.VideoWriter(str(tmp_path / "clip.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 10, (160, 120))
    for im in imgs:
        vw.write(im)
    vw.release()
    write_detections(tmp_path / "dets", "clip", gt)
    res = mine(discover_videos([tmp_path / "clip.avi"]), tmp_path / "out",
               MineOptions(prompt="car", detector="precomputed", detections=str(tmp_path / "dets")),
               workers=2, progress=False, log=lambda *_: None)
    assert res.done == ["clip"] and res.merged
    index = json.loads((tmp_path / "out" / "train.json").read_text())
    assert len(index["clip"]["01"]) == 15
    assert finalize(tmp_path / "out")["videos"] == 1


def test_yolox_pipeline_on_a_real_night_clip(shared_dir, tmp_path):
    pytest.importorskip("onnxruntime")
    pytest.importorskip("transformers")
    src = sorted((shared_dir / "data" / "night" / "person11").glob("*.jpg"))[:12]
    clip = tmp_path / "videos" / "person11"
    clip.mkdir(parents=True)
    for p in src:  # a quarter-size copy keeps the test fast
        im = cv2.imread(str(p))
        cv2.imwrite(str(clip / p.name), cv2.resize(im, (im.shape[1] // 2, im.shape[0] // 2)))
    out = tmp_path / "out"
    assert _run("--videos", clip, "--detector", "yolox", "--weights", shared_dir / "models" / "yolox-nano",
                "--prompt", "pedestrians", "--out", out, "--save-detections") == 0
    index = json.loads((out / "train.json").read_text())
    tracks = index["person11"]
    assert len(tracks) >= 1 and max(len(f) for f in tracks.values()) >= 10  # the walking person
    assert len(list((out / "detections" / "person11").glob("*.txt"))) == 12
    # the saved detections re-associate with the precomputed backend
    assert _run("--videos", clip, "--detector", "precomputed", "--detections", out / "detections",
                "--prompt", "pedestrians", "--out", tmp_path / "out2", "--no-crops") == 0
    assert json.loads((tmp_path / "out2" / "train.json").read_text()).keys() == {"person11"}
