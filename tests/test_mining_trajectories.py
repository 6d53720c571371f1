import numpy as np

from tdatrack.mining.association import RawTrack
from tdatrack.mining.trajectories import PostConfig, link_tracklets, mot_lines, postprocess, read_mot


def _track(tid, frames, fn, score=0.8):
    return RawTrack(tid, list(frames), [np.array(fn(f), float) for f in frames], [score] * len(frames), {0: 1.0})


def test_interpolation_holes_and_min_length():
    frames = list(range(0, 10)) + list(range(14, 30)) + list(range(60, 75))
    tr = _track(1, frames, lambda f: [10 + 2 * f, 20, 16, 16])
    out = postprocess([tr], (400, 200), PostConfig(min_length=5, smooth_sigma=0, link_gap=0, extend=0))
    assert len(out) == 1
    t = out[0]
    assert 12 in t.frames and not t.observed[list(t.frames).index(12)]  # a 4-frame gap: interpolated
    assert np.isclose(t.boxes[list(t.frames).index(12), 0], 34)
    assert 45 not in t.frames  # a 30-frame gap (> max_gap 20) stays a hole
    short = postprocess([_track(2, range(5), lambda f: [10, 10, 16, 16])], (400, 200), PostConfig())
    assert short == []  # under min_length
    assert postprocess([], (400, 200)) == []


def test_smoothing_reduces_jitter_and_keeps_ends():
    rng = np.random.default_rng(0)
    truth = lambda f: np.array([10 + 3 * f, 50, 20, 20])  # noqa: E731
    tr = RawTrack(1, list(range(40)), [truth(f) + np.r_[rng.normal(0, 1.5, 2), 0, 0] for f in range(40)],
                  [0.9] * 40, {0: 1})
    out = postprocess([tr], (400, 200), PostConfig(link_gap=0, extend=0))[0]
    err = np.abs(out.boxes[:, 0] - [truth(f)[0] for f in range(40)]).mean()
    raw = np.abs(np.array(tr.boxes)[:, 0] - [truth(f)[0] for f in range(40)]).mean()
    assert err < 0.8 * raw
    assert abs(out.boxes[0, 0] - 10) < 2.5 and abs(out.boxes[-1, 0] - truth(39)[0]) < 2.5  # no edge lag


def test_area_aspect_and_image_clipping():
    ok = _track(1, range(20), lambda f: [100, 50, 20, 20])
    tiny = _track(2, range(20), lambda f: [10, 10, 3, 3])
    thin = _track(3, range(20), lambda f: [10, 10, 70, 5])
    edge = _track(4, range(20), lambda f: [390, 10, 30, 20])
    out = postprocess([ok, tiny, thin, edge], (400, 200))
    assert len(out) == 2
    assert np.allclose(out[1].boxes[:, 0] + out[1].boxes[:, 2], 400)  # clipped to the image


def test_linking_across_an_occlusion_and_extension():
    a = _track(7, range(0, 30), lambda f: [10 + 2 * f, 40, 20, 20])
    b = _track(9, range(55, 80), lambda f: [10 + 2 * f, 40, 20, 20])
    other = _track(8, range(55, 80), lambda f: [10 + 2 * f, 150, 20, 20])  # same motion, elsewhere
    linked = link_tracklets([a, b, other], PostConfig())
    assert len(linked) == 2 and sorted(len(t.frames) for t in linked) == [25, 55]
    # leftover detections before a track's birth extend it backwards
    late = _track(1, range(10, 30), lambda f: [10 + 2 * f, 40, 20, 20])
    left = [(np.array([[10 + 2 * f, 40, 20, 20.]]), np.array([0.3]), np.array([0])) for f in range(30)]
    out = postprocess([late], (400, 200), PostConfig(), leftovers=left)
    assert out[0].frames[0] == 0 and out[0].observed[:10].all()


def test_mot_roundtrip(tmp_path):
    out = postprocess([_track(5, range(12), lambda f: [10 + f, 20, 16, 16])], (400, 200))
    text = mot_lines(out)
    first = text.splitlines()[0].split(",")
    assert first[0] == "1" and first[1] == "1" and first[7:] == ["-1", "-1", "-1"]
    (tmp_path / "t.txt").write_text(text)
    back = read_mot(tmp_path / "t.txt")
    assert list(back) == [1] and back[1][0][0] == 0 and len(back[1]) == 12
