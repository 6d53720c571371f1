"""The offline association (``--association offline``): tracklets, linking, births, gap filling, trust."""

import json
import shutil

import cv2
import numpy as np
import pytest

from tdatrack.cli import main
from tdatrack.mining.association import associate
from tdatrack.mining.detections import Detections
from tdatrack.mining.gapfill import GapFillConfig, GapFiller, NCCTracker, blend, make_tracker
from tdatrack.mining.mine import MineOptions
from tdatrack.mining.offline import (DETECTED, INTERPOLATED, TRACKED, CameraShift, OfflineAssociator, OfflineConfig,
                                     OfflineTrack, OfflineTrajectory, associate_offline, describe_boxes, link,
                                     link_costs, source_counts, trusted)
from tdatrack.mining.simulated import NoiseModel, simulate_noisy

from mining_helpers import three_videos

SIZE = (320, 240)


def _dets(boxes_xywh, scores):
    b = np.asarray(boxes_xywh, float).reshape(-1, 4)
    return Detections(np.concatenate([b[:, :2], b[:, :2] + b[:, 2:]], 1), scores, np.zeros(len(b)))


def _clutter(rng, n):
    """n random boxes a frame, scored up to 0.5: nothing consistent from frame to frame."""
    xy = rng.uniform([0, 0], [SIZE[0] - 20, SIZE[1] - 20], (n, 2))
    return np.concatenate([xy, np.full((n, 2), 18.0)], 1), rng.uniform(0.01, 0.5, n)


def _frames(dets_per_frame):
    return [_dets(np.concatenate([b for b, _ in f]) if f else np.zeros((0, 4)),
                  np.concatenate([s for _, s in f]) if f else np.zeros(0)) for f in dets_per_frame]


def test_tracklets_linked_across_a_gap():
    # two objects crossing the frame at constant velocity; object A is missed for 15 frames
    # (far longer than a tracklet bridges), object B passes 40 px below it all the while
    T = 60
    def a(t):
        return [20 + 3.0 * t, 60, 24, 20]

    def b(t):
        return [260 - 2.5 * t, 100, 24, 20]

    frames = []
    for t in range(T):
        f = []
        if not 20 <= t < 35:
            f.append((np.array([a(t)]), np.array([0.8])))
        f.append((np.array([b(t)]), np.array([0.7])))
        frames.append(f)
    cfg = OfflineConfig(camera=False)
    assoc = OfflineAssociator(cfg)
    for d in _frames(frames):
        assoc.update(d)
    pieces = assoc.tracklets()
    assert sorted((int(p.frames[0]), int(p.frames[-1])) for p in pieces) == [(0, 19), (0, 59), (35, 59)]
    trajs = assoc.trajectories(SIZE, T)
    assert len(trajs) == 2
    ta = next(t for t in trajs if abs(t.boxes[0, 1] - 60) < 1)
    assert list(ta.frames) == list(range(T))  # one trajectory across the gap
    gap = (ta.frames >= 20) & (ta.frames < 35)
    assert (ta.source[gap] == INTERPOLATED).all() and (ta.source[~gap] == DETECTED).all()
    truth = np.array([a(t) for t in ta.frames])
    assert np.abs(ta.boxes - truth).max() < 1e-3  # constant velocity: interpolation and smoothing are exact
    assert ta.track_id in (1, 2) and {t.track_id for t in trajs} == {1, 2}



def test_a_hidden_object_is_linked_across_its_hide_and_the_hide_stays_a_hole():
    # an object hidden for 75 frames (behind an occluder: no detection) comes back on its line;
    # the default link gap (90) bridges it, as one trajectory with a hole where it was hidden
    # (over max_gap: nothing is made up); at the former 60 frames it is two trajectories
    T, hide = 130, range(20, 95)

    def a(t):
        return [20 + 1.0 * t, 60, 24, 20]

    frames = [[] if t in hide else [(np.array([a(t)]), np.array([0.8]))] for t in range(T)]
    runs = {}
    for gap in (None, 60):
        cfg = OfflineConfig(camera=False) if gap is None else OfflineConfig(camera=False, link_gap=gap)
        assoc = OfflineAssociator(cfg)
        for d in _frames(frames):
            assoc.update(d)
        runs[gap] = assoc.trajectories(SIZE, T)
    assert OfflineConfig().link_gap == 90 and OfflineConfig().max_gap < len(hide) <= OfflineConfig().link_gap
    (one,) = runs[None]
    seen = [t for t in range(T) if t not in hide]
    assert list(one.frames) == seen and (one.source == DETECTED).all()
    assert np.abs(one.boxes - np.array([a(t) for t in seen])).max() < 1e-3
    assert sorted((int(tr.frames[0]), int(tr.frames[-1])) for tr in runs[60]) == [(0, 19 + 10), (95 - 10, T - 1)]

def _track(frames, boxes):
    f = np.asarray(frames, np.int64)
    n = len(f)
    return OfflineTrack(f, np.asarray(boxes, float), np.full(n, 0.5), np.zeros(n, np.int64),
                        np.zeros((n, 18), np.float32))


def test_link_cost_by_hand_with_the_junction_sizes_and_the_evidence():
    # A: a 40 x 40 box moving +2 px/frame in x over frames 0..19; B: from frame 25 the same motion,
    # its first 3 boxes 10 x 40 (a sliver coming out from behind an occluder, its center at the
    # object's), then 40 x 40 again. No appearance (zero descriptors: distance 0.5).
    A = _track(range(20), [[2.0 * t, 100, 40, 40] for t in range(20)])
    fb = list(range(25, 45))
    B = _track(fb, [[2.0 * t + 15, 100, 10, 40] if t < 28 else [2.0 * t, 100, 40, 40] for t in fb])
    gap = 6
    for unit, evidence in (("whole", 0.0), ("whole", 1.0), ("end", 0.0)):
        cfg = OfflineConfig(link_unit=unit, link_evidence=evidence, link_junction=3 if unit == "whole" else 0)
        s_a = 40.0
        # the end size B is compared by: with link_junction=3, its first 3 boxes (slivers:
        # sqrt(10 x 40) = 20); with 0, the median of its first link_fit = 10 (7 full, 3 slivers)
        s_b_junction = 20.0 if unit == "whole" else 40.0
        # both lines are exact (the sliver centers lie on the object's path): no motion error
        g = cfg.link_distance + cfg.link_growth * gap
        expect = 2 * np.log(g / (cfg.link_distance + cfg.link_growth)) + cfg.appearance_weight * 0.5 \
            + cfg.size_weight * abs(np.log(s_a / s_b_junction))
        expect += evidence * 2 * -np.log(1 - np.exp(-20 / 10))
        C = link_costs([A, B], cfg)
        assert C[0, 1] == pytest.approx(expect, rel=1e-9, abs=1e-9), (unit, evidence)
        assert np.isinf(C[1, 0]) and np.isinf(C[0, 0])
    # the unit of the motion error: B2 is 12 px lower and its first 8 boxes are slivers. With
    # "whole" the miss is in the larger of B2's junction size (20) and its tracklet's median (40):
    # 12 / 40 sizes; with "end", in the mean of A's 40 and the median of B2's first 10 (20): 12 / 30
    B2 = _track(fb, [[2.0 * t + 15, 112, 10, 40] if t < 33 else [2.0 * t, 112, 40, 40] for t in fb])
    for unit, size in (("whole", 40.0), ("end", 30.0)):
        cfg = OfflineConfig(link_unit=unit, link_evidence=0.0)
        g = cfg.link_distance + cfg.link_growth * gap
        expect = 4.5 * (12 / size / g) ** 2 + 2 * np.log(g / (cfg.link_distance + cfg.link_growth)) \
            + cfg.appearance_weight * 0.5 + cfg.size_weight * np.log(40.0 / 20.0)
        assert link_costs([A, B2], cfg)[0, 1] == pytest.approx(expect, rel=1e-9), unit


def test_a_size_cut_off_by_the_image_border_is_not_compared():
    # A: a 40 x 40 box moving +2 px/frame in x; its last 10 boxes are cut off by the bottom of
    # the frame (10 x 40 slivers, sqrt area 20, their centers on the path). B continues it after 6
    # frames at full size. The end sizes differ 2x (A's median over its last link_fit = 10 is
    # the sliver's): with the border known, that is no size difference; without, it is one, and
    # a ratio over link_size_ratio forbids the link.
    fa, fb = range(20), range(25, 45)
    boxes = [[2.0 * t + 15, 100, 10, 40] if t >= 10 else [2.0 * t, 100, 40, 40] for t in fa]
    A = _track(fa, boxes)
    B = _track(fb, [[2.0 * t, 100, 40, 40] for t in fb])
    A_cut = OfflineTrack(A.frames, A.boxes, A.scores, A.labels, A.desc, edge=np.arange(20) >= 10)
    cfg = OfflineConfig(link_unit="end", link_evidence=0.0)
    g = cfg.link_distance + cfg.link_growth * 6
    common = 2 * np.log(g / (cfg.link_distance + cfg.link_growth)) + cfg.appearance_weight * 0.5
    # both lines are exact: no motion error; the unit, the mean end size, is 30 either way
    assert link_costs([A, B], cfg)[0, 1] == pytest.approx(common + cfg.size_weight * np.log(2.0), rel=1e-9)
    assert link_costs([A_cut, B], cfg)[0, 1] == pytest.approx(common, rel=1e-9)
    strict = OfflineConfig(link_unit="end", link_evidence=0.0, link_size_ratio=1.5)
    assert np.isinf(link_costs([A, B], strict)[0, 1]) and np.isfinite(link_costs([A_cut, B], strict)[0, 1])
    # concat and _select carry the flags
    assert list(A_cut.concat(B).edge) == [False] * 10 + [True] * 10 + [False] * 20


def test_tracklets_follow_a_box_cut_off_by_the_border():
    # an object at the bottom of the frame (a 6 px high sliver of it in view) widens from 12 to
    # 42 px in one frame (it comes out from behind something): a sqrt-area ratio of 1.9, over
    # max_size_ratio. The box touches the border, so its size is not the object's: one tracklet
    # with edge_px on, two without; no image, no border (two).
    W, H = SIZE
    img = np.zeros((H, W, 3), np.uint8)
    runs = {}
    for name, edge_px, image in (("edge", 1.0, img), ("off", -1.0, img), ("no image", 1.0, None)):
        a = OfflineAssociator(OfflineConfig(camera=False, edge_px=edge_px))
        for k in range(20):
            w = 12.0 if k < 10 else 42.0
            x = 150 + k - w / 2
            a.update(_dets([[x, H - 6.0, w, 6.0]], [0.6]), image)
        runs[name] = [(int(t.frames[0]), int(t.frames[-1])) for t in a.tracklets()]
    assert runs == {"edge": [(0, 19)], "off": [(0, 9), (10, 19)], "no image": [(0, 9), (10, 19)]}


def test_camera_shift_holds_a_pan_through_a_frame_it_cannot_measure():
    # the window pans 4 px a frame over a textured ground; frame 5 is another picture (a flash,
    # a cut): the peaks into and out of it are weak. Held, the pan goes on through both; with
    # hold off the two unmeasured steps are 0.
    rng = np.random.default_rng(2)
    ground = cv2.GaussianBlur(rng.integers(0, 255, (300, 500)).astype(np.uint8), (0, 0), 3)
    other = cv2.GaussianBlur(rng.integers(0, 255, (240, 320)).astype(np.uint8), (0, 0), 3)
    frames = [other if t == 5 else ground[30:270, 4 * t:4 * t + 320] for t in range(10)]
    for hold in (True, False):
        cam = CameraShift(rel_response=0.35, hold=hold)
        for f in frames:
            cam.update(f.copy())
        steps = np.diff(np.asarray(cam.offsets), axis=0)
        expect = [-4.0 if hold or t not in (4, 5) else 0.0 for t in range(9)]
        # the peak is found at half scale (320 -> 160 px), to about 0.1 of its pixels
        assert np.allclose(steps[:, 0], expect, atol=0.25), (hold, steps[:, 0])
        assert np.allclose(steps[:, 1], 0, atol=0.25)


def test_a_long_track_keeps_its_continuation_from_a_short_fragment():
    # A (40 detections) and a 4-detection fragment F beside its last 10 frames (more than
    # link_overlap: once F has taken C, A cannot follow) both end near where C starts, and F's line
    # points at C's start a little better. By motion alone F takes C and A is cut off; with the
    # evidence term (a 4-detection piece may be clutter) the long track takes it.
    fa, ff, fc = range(40), [30, 33, 36, 39], range(46, 80)
    A = _track(fa, [[2.0 * t, 100, 30, 30] for t in fa])
    F = _track(ff, [[2.0 * t + 4, 101, 30, 30] for t in ff])
    C = _track(fc, [[2.0 * t + 3, 100, 30, 30] for t in fc])
    plain = OfflineConfig(link_unit="whole", link_evidence=0.0)
    costs = link_costs([A, F, C], plain)
    assert costs[1, 2] < costs[0, 2] < np.inf
    assert sorted((len(t), int(t.frames[0])) for t in link([A, F, C], plain)) == [(4 + 34, 30), (40, 0)]
    weighed = OfflineConfig(link_unit="whole", link_evidence=1.0)
    assert sorted((len(t), int(t.frames[0])) for t in link([A, F, C], weighed)) == [(4, 30), (40 + 34, 0)]


def test_a_low_score_target_is_born_and_clutter_is_not():
    # a 21-px target scored 0.25-0.5 (under the online births' 0.55) in 80 % of 100 frames, among
    # 2 random false positives a frame scored up to 0.5
    rng = np.random.default_rng(3)
    T = 100
    frames = []
    for t in range(T):
        f = [_clutter(rng, 2)]
        if rng.random() < 0.8:
            f.append((np.array([[40 + 1.5 * t, 120 + 0.5 * t, 21, 21]]), rng.uniform(0.25, 0.5, 1)))
        frames.append(f)
    dets = _frames(frames)
    assert associate(dets) == []  # the online associator never starts it
    trajs = associate_offline(dets, config=OfflineConfig(camera=False), image_size=SIZE)
    assert len(trajs) == 1  # the target, and no trajectory of clutter
    t = trajs[0]
    assert t.frames[0] <= 2 and t.frames[-1] >= T - 3
    truth = np.array([[40 + 1.5 * f, 120 + 0.5 * f, 21, 21] for f in t.frames])
    assert np.abs(t.boxes - truth).max() < 1.0
    assert 0 < t.confidence <= 1


def _square_video(T=15, gap=range(5, 10)):
    """A textured 16-px square on a flat gray ground, moving 3 px a frame right; in the gap it
    also dips 8 px down and back: what a straight line between the gap's ends misses."""
    rng = np.random.default_rng(0)
    tex = rng.integers(0, 255, (16, 16, 3)).astype(np.uint8)
    pos, boxes, images = np.array([40.0, 50.0]), [], []
    dips = dict(zip(gap, [4, 4, 0, -4, -4]))
    for t in range(T):
        img = np.full((160, 200, 3), 90, np.uint8)
        x, y = int(pos[0]), int(pos[1])
        img[y:y + 16, x:x + 16] = tex
        images.append(img)
        boxes.append([x, y, 16, 16])
        pos += [3, dips.get(t + 1, 0)]
    return images, np.array(boxes, float)


def _trajectory(boxes, gap):
    src = np.full(len(boxes), DETECTED)
    src[list(gap)] = INTERPOLATED
    b = boxes.copy()
    a, z = gap[0] - 1, gap[-1] + 1
    for t in gap:  # what interpolation gives
        w = (t - a) / (z - a)
        b[t] = (1 - w) * boxes[a] + w * boxes[z]
    return OfflineTrajectory(1, np.arange(len(boxes)), b, np.ones(len(boxes)), src == DETECTED, 0, source=src)


def test_forward_backward_gap_filling_on_a_moving_square():
    gap = range(5, 10)
    images, truth = _square_video(gap=gap)
    tr = _trajectory(truth, gap)
    assert np.abs(tr.boxes[7] - truth[7]).max() > 3  # the straight line is off
    filler = GapFiller(GapFillConfig(tracker="ncc"))
    assert filler.gaps([tr]) == [(0, 4, 10, 4, 10)]
    stats = filler.fill([tr], enumerate(images))
    assert (stats.gaps, stats.frames, stats.tracked) == (1, 5, 5)
    assert (tr.source[list(gap)] == TRACKED).all()
    assert np.abs(tr.boxes - truth).max() < 1e-6  # both passes exact: the blend is exact
    assert source_counts([tr]) == {"detected": 10, "tracked": 5, "interpolated": 0, "extrapolated": 0}


class _Drift:
    """A fake single-object tracker: the init box moved by ``step`` px a frame along x."""

    name = "drift"

    def __init__(self, step):
        self.step = step

    def init(self, image, box):
        self.box = np.array(box, float)

    def track(self, image):
        self.box = self.box + [self.step, 0, 0, 0]
        return tuple(self.box), 1.0


def test_blend_weights_and_disagreeing_passes_stay_untrusted():
    # forward from x=0 at frame 0, backward from x=40 at frame 4 (both 10 px wide)
    fwd = [np.array([10.0 * k, 0, 10, 10]) for k in (1, 2, 3)]
    bwd = [np.array([40.0 - 10 * k, 0, 10, 10]) for k in (3, 2, 1)]
    boxes, agree = blend(fwd, bwd, 0, 4, 0.5)
    assert agree.all() and np.allclose(boxes[:, 0], [10, 20, 30])
    bwd_far = [b + [5, 0, 0, 0] for b in bwd]  # 5 px apart on 10-px boxes: IoU 1/3
    boxes, agree = blend(fwd, bwd_far, 0, 4, 0.5)
    assert not agree.any()
    # the weights: the forward box by (b - t) / (b - a)
    assert np.isclose(boxes[0, 0], 0.75 * 10 + 0.25 * 15)
    # a tracker that drifts: forward and backward passes part ways → the frames stay interpolated
    gap = range(5, 10)
    images, truth = _square_video(gap=gap)
    tr = _trajectory(truth, gap)
    before = tr.boxes.copy()
    stats = GapFiller(tracker=_Drift(6.0)).fill([tr], enumerate(images))
    assert stats.tracked < stats.frames == 5
    untrusted = tr.source == INTERPOLATED
    assert untrusted.any() and np.allclose(tr.boxes[untrusted], before[untrusted])
    assert list(trusted(tr.source)) == [s in (DETECTED, TRACKED) for s in tr.source]


def test_trackers_are_pluggable():
    assert make_tracker("none") == ("none", None)
    name, trk = make_tracker("ncc")
    assert name == "ncc" and isinstance(trk, NCCTracker)
    assert make_tracker("kcf")[0] == "kcf"
    with pytest.raises(Exception, match="nanotrack"):
        make_tracker("nanotrack", model_dir=None)
    with pytest.raises(Exception, match="unknown"):
        make_tracker("sot9000")


def test_camera_shift_and_appearance():
    rng = np.random.default_rng(1)
    ground = cv2.GaussianBlur(rng.integers(0, 255, (400, 600, 3)).astype(np.uint8), (0, 0), 3)
    cam = CameraShift()
    for dx, dy in [(0, 0), (6, -4), (10, 0)]:
        cam.update(ground[60 + dy:300 + dy, 80 + dx:400 + dx].copy())
    # the content moves opposite to the window: frame 0's point is at -dx, -dy
    assert np.allclose(cam.offsets[1], [-6, 4], atol=0.5) and np.allclose(cam.offsets[2], [-10, 0], atol=0.5)
    img = ground[:240, :320]
    boxes = np.array([[10.0, 10, 40, 30], [100, 50, 40, 30], [-50, -50, 10, 10]])
    d = describe_boxes(img, boxes)
    assert d.shape == (3, 18) and np.isclose(np.linalg.norm(d[0, :16]), 1) and not d[2].any()
    assert np.isclose(d[0, :16] @ describe_boxes(img, boxes[:1])[0, :16], 1)


def test_noise_model_knobs():
    T = 2000
    gt = np.tile([[100.0, 80.0, 40.0, 30.0]], (T, 1))
    dets = simulate_noisy(gt, (640, 360), np.random.default_rng(0),
                          NoiseModel(miss=0.3, scores="low", jitter=0.0, fp=2.0))
    hits = [d for d in dets if (np.abs(d.boxes - [100, 80, 140, 110]).sum(1) < 1e-3).any()]
    assert abs(len(hits) / T - 0.7) < 0.03  # independent misses
    n_fp = np.mean([len(d) for d in dets]) - len(hits) / T
    assert abs(n_fp - 2.0) < 0.1
    target_scores = np.concatenate([d.scores[(np.abs(d.boxes - [100, 80, 140, 110]).sum(1) < 1e-3)] for d in hits])
    assert target_scores.min() >= 0.15 and target_scores.max() <= 0.45
    assert all(d.scores[(np.abs(d.boxes - [100, 80, 140, 110]).sum(1) >= 1e-3)].max(initial=0) <= 0.5 for d in dets)
    with pytest.raises(Exception, match="scores"):
        NoiseModel(scores="medium")


# ----------------------------------------------------------------------------- the pipeline


@pytest.fixture()
def tiny(tmp_path):
    return tmp_path, three_videos(tmp_path)


def _run(root, out, *extra):
    return main(["mine", "--quiet", "--videos", str(root / "videos"), "--detector", "precomputed",
                 "--detections", str(root / "dets"), "--prompt", "car", "--out", str(out),
                 "--association", "offline", *map(str, extra)])


def test_trust_rule_in_the_index_crops_and_report(tiny):
    root, gts = tiny
    out = root / "out"
    assert _run(root, out) == 0
    part = json.loads((out / "parts" / "a.json").read_text())
    index = json.loads((out / "train.json").read_text())
    # video a: frames 4, 9, 14, 19 missed; 4, 9, 14 tracked (the passes agree), 19 extrapolated
    assert part["provenance"]["01"] == {"first": 0, "sources": "ddddtddddtddddtdddde"}
    assert part["gapfill"]["tracker"] == "ncc" and part["gapfill"]["tracked"] == 6
    assert sorted(index["a"]["01"]) == [f"{f:06d}" for f in range(19)]  # the untrusted last frame left out
    x1, _, _, y2 = index["a"]["01"]["000009"]  # a tracked frame: the object's box
    first = index["a"]["01"]["000000"]
    k = int(np.argmin([abs(first[0] - g[0]) + abs(first[1] - g[1]) for g in gts["a"][0]]))
    g = gts["a"][9, k]
    assert abs(x1 - g[0]) < 1.5 and abs(y2 - (g[1] + g[3])) < 1.5
    counts = part["frames_by_source"]
    assert counts == {"detected": 32, "tracked": 6, "interpolated": 0, "extrapolated": 2}
    assert part["trusted_frames"] == 38 == sum(len(v) for v in index["a"].values())
    n_crops = sum(1 for _ in (out / "crop511").rglob("*.x.jpg"))
    assert n_crops == sum(len(f) for v in index.values() for f in v.values())
    report = json.loads((out / "report.json").read_text())
    assert report["trusted_frames"] == n_crops and report["frames_by_source"]["extrapolated"] == 2
    assert "trusted" in (out / "report.md").read_text()
    # without gap filling the missed frames are interpolated, and left out of training
    assert _run(root, root / "out2", "--gapfill", "none") == 0
    part = json.loads((root / "out2" / "parts" / "a.json").read_text())
    assert part["provenance"]["01"]["sources"] == "ddddiddddiddddidddde" and part["trusted_frames"] == 32


def test_other_associations_keep_their_fingerprint():
    fp = MineOptions(association="tdatrack").fingerprint()
    assert "gapfill" not in fp and "gapfill_model" not in fp and "link_gap" not in fp
    assert MineOptions().fingerprint()["gapfill"] == "ncc"  # offline, the default
    assert MineOptions().fingerprint()["link_gap"] == OfflineConfig().link_gap


def test_the_link_gap_is_an_option_of_the_offline_miner(tiny, capsys):
    root, _ = tiny
    assert _run(root, root / "out", "--link-gap", "-1") == 2
    assert capsys.readouterr().err.strip() == "error: --link-gap must be 0 or more, got -1"
    assert _run(root, root / "out", "--link-gap", "0") == 0  # no linking: the tracklets as they are
    options = json.loads((root / "out" / "mine.json").read_text())["options"]
    assert options["link_gap"] == 0 and options["max_gap"] == 60


def test_offline_resumes_and_failures_do_not_lose_finished_videos(tiny, capsys):
    root, _ = tiny
    out = root / "out"
    (root / "videos" / "b" / "000007.jpg").write_bytes(b"not a jpeg")  # an unreadable frame
    (root / "dets" / "c" / "000003.txt").write_text("1,2,3,4,0.9\n")  # a detector error
    assert _run(root, out) == 1
    err = capsys.readouterr().err
    assert "cannot read image" in err and "000003.txt:1: expected 6 values" in err
    assert sorted(json.loads((out / "train.json").read_text())) == ["a"]
    assert sorted(json.loads((out / "report.json").read_text())["failed_videos"]) == ["b", "c"]
    assert not list((out / "crop511").glob(".*partial"))
    (root / "videos" / "b" / "000007.jpg").unlink()
    (root / "dets" / "c" / "000003.txt").unlink()
    stamp = (out / "parts" / "a.json").stat().st_mtime_ns
    assert _run(root, out) == 0  # a rerun mines only what failed
    assert (out / "parts" / "a.json").stat().st_mtime_ns == stamp
    done = {p: (out / p).read_bytes() for p in ("train.json", "tracks/a.txt", "tracks/b.txt", "parts/b.json")}
    # a killed run (a video's part never written) resumes to the same output
    (out / "parts" / "b.json").unlink()
    (out / "train.json").unlink()
    shutil.rmtree(out / "crop511" / "b")
    assert _run(root, out) == 0
    assert "2 already done" in capsys.readouterr().out
    again = {p: (out / p).read_bytes() for p in done}
    part_old, part_new = json.loads(done.pop("parts/b.json")), json.loads(again.pop("parts/b.json"))
    for p in (part_old, part_new):
        p.pop("seconds"), p.pop("detector_fps"), p.pop("association_fps"), p["gapfill"].pop("seconds")
        p["gapfill"].pop("fps_per_object")
    assert part_old == part_new and done == again
    # other options on the same folder are refused
    assert _run(root, out, "--gapfill", "kcf") == 2
    assert "other options" in capsys.readouterr().err


def _track(frames, boxes):
    from tdatrack.mining.offline import OfflineTrack

    f = np.asarray(frames, np.int64)
    b = np.asarray(boxes, float)
    return OfflineTrack(f, b, np.full(len(f), 0.5), np.zeros(len(f), np.int64), np.zeros((len(f), 18), np.float32))


def test_crossing_resolved_by_the_whole_approach_and_departure():
    from tdatrack.mining.offline import contacts, resolve_crossings

    # A moves down and B up, side by side, overlapping in frames ~25-35; the tracklets swapped
    # identities in the contact (each took the other's detections from frame 30 on)
    rng = np.random.default_rng(0)
    T = 60

    def a(t):
        return [100 + 0.2 * t, 40 + 2.0 * t, 30, 40]

    def b(t):
        return [104 - 0.2 * t, 160 - 2.0 * t, 30, 40]

    jit = lambda box: np.asarray(box) + rng.normal(0, 1.0, 4) * [1, 1, 0, 0]  # noqa: E731
    P = _track(range(T), [jit(a(t) if t < 30 else b(t)) for t in range(T)])
    Q = _track(range(T), [jit(b(t) if t < 30 else a(t)) for t in range(T)])
    found = contacts([P, Q], 0.4)
    assert found and all(21 <= s <= 30 <= e <= 39 for s, e, _, _ in found)
    out = resolve_crossings([P, Q], OfflineConfig(camera=False))
    assert len(out) == 2
    for tr in out:  # each track now follows one object all along (the GT, not the input)
        truth = [a(t) if abs(tr.boxes[0, 1] - a(0)[1]) < 10 else b(t) for t in tr.frames]
        assert np.abs(tr.boxes[:, 1] - np.asarray(truth)[:, 1]).max() < 6
    # tracklets that did not swap are left as they are
    P2 = _track(range(T), [jit(a(t)) for t in range(T)])
    Q2 = _track(range(T), [jit(b(t)) for t in range(T)])
    same = resolve_crossings([P2, Q2], OfflineConfig(camera=False))
    assert sorted(tuple(np.round(t.boxes[-1], 3)) for t in same) == \
        sorted(tuple(np.round(t.boxes[-1], 3)) for t in (P2, Q2))
    # off: as they came
    off = resolve_crossings([P, Q], OfflineConfig(camera=False, crossing_min=0))
    assert off[0] is P and off[1] is Q


_KILLER = """
import os, signal, sys
import tdatrack.mining.pipeline as pl
real = pl.write_contact_sheet
def killed(path, sheet):  # video b: its tracks and crops are placed, its contact sheet and part are not
    if path.stem == "b":
        os.kill(os.getpid(), signal.SIGKILL)
    return real(path, sheet)
pl.write_contact_sheet = killed
from tdatrack.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _outputs(out):
    """Every output file's bytes, but the timings (report.json's and the parts' seconds and speeds)."""
    got = {}
    for p in sorted(out.rglob("*")):
        if not p.is_file():
            continue
        rel = str(p.relative_to(out))
        if rel.endswith(".json") and rel.startswith(("parts/", "report.json")):
            doc = json.loads(p.read_text())
            for d in [doc, *doc.get("per_video", [])]:
                for k in ("seconds", "detector_fps", "association_fps", "fps"):
                    d.pop(k, None)
                if isinstance(d.get("gapfill"), dict):
                    d["gapfill"].pop("seconds", None), d["gapfill"].pop("fps_per_object", None)
            got[rel] = doc
        elif rel != "report.md":
            got[rel] = p.read_bytes()
    return got


def test_a_run_killed_mid_video_resumes_to_the_same_output(tiny):
    """A real SIGKILL (no cleanup runs) in the middle of video b, under the default association;
    the rerun mines b again and ends where an uninterrupted run does."""
    import subprocess
    import sys

    root, _ = tiny
    args = ["mine", "--quiet", "--videos", str(root / "videos"), "--detector", "precomputed",
            "--detections", str(root / "dets"), "--prompt", "car"]
    killed = root / "killed"
    proc = subprocess.run([sys.executable, "-c", _KILLER, *args, "--out", str(killed)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == -9, proc.stderr[-2000:]
    assert (killed / "parts" / "a.json").is_file() and not (killed / "parts" / "b.json").exists()
    assert (killed / "tracks" / "b.txt").is_file() and not (killed / "train.json").exists()
    assert main([*args, "--out", str(killed)]) == 0
    clean = root / "clean"
    assert main([*args, "--out", str(clean)]) == 0
    got, want = _outputs(killed), _outputs(clean)
    assert sorted(got) == sorted(want)
    assert "provenance" in want["parts/b.json"]  # the default association is the offline one
    for k in want:
        assert got[k] == want[k], k
