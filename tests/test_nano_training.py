"""Training TDA-Nano (``arch: tdanano``): NanoTrack's targets and loss, its samples, the actors
and the trainer's TDA-Nano path.

(a) labels: the grid is the tracker's, hand-computed positives / negatives / distances, and the
    tracker decoding a map of labels gives the labelled box back (decode(labels(box)) == box);
(b) loss: hand-computed values; finite, non-zero gradients, decreasing on a fixed batch; at its
    zero initialisation TDA-Nano's first loss is NanoTrack's, exactly;
(c) samples: NanoTrack's crops, RGB, the TCTrack path untouched;
(d) the trainer: baseline and TDA iterations, what trains in each phase, the discriminators'
    widths, checkpoints (model.pt a TDA-Nano checkpoint) and exact resume; pretrained weights;
(e) with ../shared: the real NanoTrack v2 weights score these targets as a trained network should.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import torch
from test_training import BlobSet, sets, small_cfg

from tdatrack.data.nano_labels import (
    NanoGeometry,
    NanoLabelConfig,
    decode_points,
    nano_labels,
)
from tdatrack.data.sampler import AugmentConfig, TrackingSamples
from tdatrack.errors import TdaError
from tdatrack.models.nanotrack import NanoTrackNet, save_nanotrack
from tdatrack.models.tdanano import (
    TDANanoConfig,
    TDANanoNet,
    load_tdanano,
    save_tdanano,
)
from tdatrack.tracking.nano_tracker import NanoTrackConfig, NanoTracker
from tdatrack.train.config import load_train_config
from tdatrack.train.nano_losses import NanoLossConfig, nano_tracking_loss, point_iou
from tdatrack.train.trainer import Trainer

ALL = NanoLabelConfig(pos_num=10_000, neg_num=10_000, neg_pair_num=10_000)  # no sampling


@pytest.fixture(autouse=True, scope="module")
def _threads():
    before = torch.get_num_threads()
    torch.set_num_threads(min(2, before))
    yield
    torch.set_num_threads(before)


def nano_cfg(out, da=True, frames=2, **optim):
    cfg = small_cfg(out, da=da, **optim)
    cfg.arch = "tdanano"
    cfg.data.num_prev = frames - 1
    cfg.nano.model = TDANanoConfig(frames=frames)
    return cfg


def _batch(trainer, domain):
    return trainer._to(next(iter(trainer._loader(domain, 0))))


def _quiet(*_):
    pass


# ------------------------------------------------------------------ (a) labels

def test_the_grid_is_the_trackers():
    geo = NanoGeometry()
    tracker = NanoTracker(NanoTrackNet())
    px, py = geo.points()
    assert geo.score_size == NanoTrackConfig().score_size == 16 and geo.offset == -1.0
    assert np.array_equal(px, tracker.grid_x) and np.array_equal(py, tracker.grid_y)
    assert px[0, 8] == 127 and py[8, 0] == 127  # point (8, 8) on the crop center


def test_labels_of_a_centred_square_box():
    geo = NanoGeometry(targets=ALL)
    lab = nano_labels((79, 79, 175, 175), geo)  # 96 x 96 around pixel 127 = point (8, 8)
    cls, loc = lab["label_cls"][0], lab["label_loc"]
    # positive ellipse: radius 24 px; the points 0, 16 and 16 sqrt(2) = 22.6 px away: a 3 x 3 block
    assert set(zip(*np.nonzero(cls == 1))) == {(i, j) for i in (7, 8, 9) for j in (7, 8, 9)}
    # negatives outside radius 48 px = 3 points: the 29 lattice points with i^2 + j^2 <= 9 are not
    assert (cls == 0).sum() == 256 - 29 and (cls == -1).sum() == 29 - 9
    assert cls[8, 5] == -1 and cls[8, 4] == 0  # 48 px away: on the ellipse, not outside it
    assert np.array_equal(loc[:, 8, 8], [48, 48, 48, 48])
    assert np.array_equal(loc[:, 7, 9], [48 + 16, 48 - 16, 48 - 16, 48 + 16])  # point (143, 111)


def test_labels_of_an_oblong_box():
    geo = NanoGeometry(targets=ALL)
    box = (100, 90, 180, 150)  # center (140, 120), 80 x 60: positive half-axes 20 and 15 px
    lab = nano_labels(box, geo)
    # points x 127, 143 (columns 8, 9) and y 111, 127 (rows 7, 8): e.g. (127, 111):
    # (13/20)^2 + (9/15)^2 = 0.78 < 1; (159, 127): (19/20)^2 + (7/15)^2 = 1.12 > 1
    assert set(zip(*np.nonzero(lab["label_cls"][0] == 1))) == {(7, 8), (7, 9), (8, 8), (8, 9)}
    assert np.array_equal(lab["label_loc"][:, 8, 8], [127 - 100, 127 - 90, 180 - 127, 150 - 127])


def test_the_published_counts_are_drawn_at_random():
    geo = NanoGeometry()  # pos_num 16, neg_num 48
    big = (27, 27, 227, 227)  # 200 px: 45 points inside its positive ellipse
    a = nano_labels(big, geo, np.random.default_rng(0))["label_cls"]
    b = nano_labels(big, geo, np.random.default_rng(1))["label_cls"]
    full = nano_labels(big, NanoGeometry(targets=ALL))["label_cls"]
    for lab in (a, b):
        assert (lab == 1).sum() == 16 and (lab == 0).sum() == 48
        assert (full[lab == 1] == 1).all() and (full[lab == 0] == 0).all()
    assert not np.array_equal(a, b)


def test_negative_pairs_and_the_nearest_positive_rule():
    geo = NanoGeometry(targets=ALL)
    box = (79, 79, 175, 175)
    neg = nano_labels(box, geo, background=True)
    pos = nano_labels(box, geo)["label_cls"] == 1
    # the other object's center points are negatives, everything else ignored, nothing to regress
    assert (neg["label_cls"][pos] == 0).all() and (neg["label_cls"] == 0).sum() == pos.sum()
    assert (neg["label_cls"] == 1).sum() == 0 and not neg["label_loc"].any()
    # a thin box between two columns of points: no point in its positive ellipse
    thin = (130, 60, 140, 200)  # center x 135, half-axis 2.5 px: the points sit at 127 and 143
    assert (nano_labels(thin, geo)["label_cls"] == 1).sum() == 0
    near = nano_labels(thin, NanoGeometry(targets=NanoLabelConfig(nearest_positive=True)))["label_cls"][0]
    assert (near == 1).sum() == 0  # the nearest point (127 or 143) is outside the 10 px wide box
    small = (120, 125, 140, 145)  # 20 x 20 around (130, 135): the points (127, 127) and (127, 143)
    assert (nano_labels(small, geo)["label_cls"] == 1).sum() == 0  # are (3/5)^2 + (8/5)^2 > 1 away
    near = nano_labels(small, NanoGeometry(targets=NanoLabelConfig(nearest_positive=True)))["label_cls"][0]
    assert list(zip(*np.nonzero(near == 1))) == [(8, 8)]  # the first of the two, inside the box


class _Maps:
    """A stand-in network: the search crop's 'features' are ignored, the maps fixed."""

    def __init__(self, cls, loc):
        self.cls, self.loc = cls, loc

    def backbone(self, x):
        return x

    def head(self, zf, xf):
        return self.cls, self.loc


def test_the_tracker_decodes_the_labels_back_to_the_box():
    rng = np.random.default_rng(0)
    geo = NanoGeometry(targets=ALL)
    for _ in range(20):
        x1, y1 = rng.uniform(20, 150, 2)
        box = (x1, y1, x1 + rng.uniform(10, 100), y1 + rng.uniform(10, 100))
        loc = nano_labels(box, geo)["label_loc"]
        dec = decode_points(loc, geo)
        # the tracker's own formulas, on its own grid: x1 = px - l, y1 = py - t, x2 = px + r, y2 = py + b
        t = NanoTracker(NanoTrackNet())
        tracked = np.stack([t.grid_x - loc[0], t.grid_y - loc[1], t.grid_x + loc[2], t.grid_y + loc[3]])
        assert np.allclose(dec, np.asarray(box)[:, None, None], atol=1e-4)
        assert np.allclose(tracked, dec, atol=1e-4)

    # end to end: maps that label a box moved by (dx, dy) crop pixels move the tracker there
    image = rng.integers(0, 255, (300, 400, 3), dtype=np.uint8)
    tracker = NanoTracker(_Maps(None, None))
    tracker.init(image, (150, 100, 60, 40))
    scale_z, _ = tracker._search_region()
    w, h = tracker.size * scale_z  # the box in search-crop pixels
    dx, dy = 21.0, -13.0
    box = (127 + dx - w / 2, 127 + dy - h / 2, 127 + dx + w / 2, 127 + dy + h / 2)
    lab = nano_labels(box, geo)
    logits = np.where(lab["label_cls"] == 1, 5.0, -5.0)
    tracker.model = _Maps(torch.from_numpy(np.concatenate([-logits, logits])[None]).float(),
                          torch.from_numpy(lab["label_loc"][None]))
    (bx, by, bw, bh), _ = tracker.track(image)
    assert bx + bw / 2 == pytest.approx(180 + dx / scale_z, abs=1e-3)
    assert by + bh / 2 == pytest.approx(120 + dy / scale_z, abs=1e-3)
    assert (bw, bh) == pytest.approx((60, 40), abs=1e-3)


# ------------------------------------------------------------------ (b) loss

def test_loss_values_by_hand():
    p = torch.tensor([[10.0, 10, 10, 10], [10, 10, 10, 10], [5, 10, 15, 10]])
    t = torch.tensor([[10.0, 10, 10, 10], [20, 20, 20, 20], [10, 10, 10, 10]])
    # identical: (400 + 1) / (400 + 1); inside a 40 x 40: 401 / 1601; shifted: I = 15 * 20 = 300
    assert point_iou(p, t).tolist() == pytest.approx([0.0, 1 - 401 / 1601, 1 - 301 / 501])
    assert point_iou(p, t, "log")[1].item() == pytest.approx(-math.log(401 / 1601), rel=1e-6)
    label = torch.full((1, 1, 16, 16), -1.0)
    label[0, 0, 8, 8], label[0, 0, 0, :3] = 1, 0
    out = {"cls": torch.zeros(1, 2, 16, 16), "loc": torch.full((1, 4, 16, 16), 10.0)}
    batch = {"label_cls": label, "label_loc": torch.full((1, 4, 16, 16), 20.0)}
    losses = nano_tracking_loss(out, batch, NanoLossConfig(cls_weight=2.0))
    assert losses["cls"].item() == pytest.approx(math.log(2))  # equal logits: -log 0.5 either side
    assert losses["iou"].item() == pytest.approx(1 - 401 / 1601)
    assert losses["total"].item() == pytest.approx(2 * math.log(2) + 1 - 401 / 1601)
    # no positive: no regression term, still a graph
    batch["label_cls"] = torch.where(label == 1, torch.zeros_like(label), label)
    assert nano_tracking_loss(out, batch, NanoLossConfig())["iou"].item() == 0.0
    with pytest.raises(TdaError, match="nano.loss.iou"):
        NanoLossConfig(iou="l1")


def _fixed_nano_batch(n=2, frames=1, seed=0):
    ds = TrackingSamples([BlobSet(seed=1)], NanoGeometry(), n, num_prev=frames - 1, frame_range=5, seed=seed)
    return {k: torch.stack([ds[i][k] for i in range(n)]) for k in ds[0]}


def test_the_loss_gives_finite_gradients_and_decreases_on_a_fixed_batch():
    torch.manual_seed(0)
    net = NanoTrackNet()
    b = _fixed_nano_batch()
    assert (b["label_cls"] == 1).sum() > 0 and (b["label_cls"] == 0).sum() > 0
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    losses = []
    for step in range(6):
        cls, loc = net(b["template"], b["search"][:, -1])
        out = nano_tracking_loss({"cls": cls, "loc": loc}, b, NanoLossConfig())
        opt.zero_grad()
        out["total"].backward()
        if step == 0:
            grads = {n: p.grad for n, p in net.named_parameters()}
            assert all(g is not None and torch.isfinite(g).all() for g in grads.values())
            for n in ("head.cls_pred.weight", "head.bbox_pred.weight", "backbone.stem.weight"):
                assert grads[n].abs().sum() > 0, n
        losses.append(float(out["total"].detach()))
        opt.step()
    assert all(math.isfinite(v) for v in losses) and losses[-1] < losses[0]


def test_a_zero_init_tda_nano_starts_from_nanotracks_loss(tmp_path):
    tr = Trainer(nano_cfg(tmp_path, da=False, freeze_epochs=0), device="cpu", sets=sets(), progress=False)
    tr._set_mode(0)
    tr._build_optimizer(0)
    s = _batch(tr, "source")
    base = NanoTrackNet()
    base.load_state_dict({k: v for k, v in tr.model.state_dict().items() if k.startswith(("backbone.", "head."))})
    with torch.no_grad():
        cls, loc = base(s["template"], s["search"][:, -1])
        want = nano_tracking_loss({"cls": cls, "loc": loc}, s, tr.cfg.nano.loss)
    logs = tr.step(s, None)
    assert {k: logs[k] for k in want} == {k: float(v) for k, v in want.items()}  # exactly
    # the base is frozen: only the temporal parameters have gradients
    temporal = {id(p) for p in tr.model.temporal_parameters()}
    assert all((p.grad is not None) == (id(p) in temporal) for p in tr.model.parameters())
    assert tr.model.calibration["6"].alpha.weight.grad.abs().sum() > 0
    assert tr.model.memory.gate.grad.abs().sum() > 0


# ------------------------------------------------------------------ (c) samples

def test_samples_are_nanotracks_crops_in_rgb():
    geo = NanoGeometry()
    kw = {"num_prev": 3, "frame_range": 5, "seed": 3,
          "search_aug": AugmentConfig(shift=0, scale=0, blur=0, color=0)}
    rgb = TrackingSamples([BlobSet()], geo, 4, **kw)
    bgr = TrackingSamples([BlobSet()], geo, 4, rgb=False, **kw)
    a, b = rgb[1], bgr[1]
    assert a["template"].shape == (3, 127, 127) and a["search"].shape == (4, 3, 255, 255)
    assert a["label_cls"].shape == (1, 16, 16) and a["label_loc"].shape == (4, 16, 16)
    assert torch.equal(a["search"], b["search"].flip(-3)) and torch.equal(a["template"], b["template"].flip(0))
    assert torch.equal(a["label_cls"], b["label_cls"])
    # without a shift the target sits on the crop center, pixel 127, at the cache's scale (255 px window)
    x1, y1, x2, y2 = a["bbox"].tolist()
    assert ((x1 + x2) / 2, (y1 + y2) / 2) == pytest.approx((127, 127), abs=0.5)
    assert a["label_cls"][0, 8, 8] == 1
    # the blob is (40, 200, 230) BGR in the cache: RGB puts 230 first
    assert a["search"][0, :, 127, 127].tolist() == [230, 200, 40]


# ------------------------------------------------------------------ (d) the trainer

def test_configuration_errors():
    assert load_train_config("cpu-tiny", ["arch=tdanano"]).arch == "tdanano"
    for overrides, match in ((["arch=siamfc"], "arch must be"),
                             (["arch=tdanano", "data.num_prev=2"], "nano.model.frames"),
                             (["arch=tdanano", "data.legacy_positive=true"], "legacy_positive"),
                             (["arch=tdanano", "optim.feature_cache=true"], "feature_cache"),
                             (["arch=tdanano", "nano.labels.pos_ellipse=0.8"], "pos_ellipse"),
                             (["arch=tdanano", "nano.loss.iou=mse"], "nano.loss.iou")):
        with pytest.raises(TdaError, match=match):
            load_train_config("cpu-tiny", overrides)
    with pytest.raises(TdaError, match="recipe"):
        load_train_config("paper", ["arch=tdanano", "data.num_prev=3"])


def test_baseline_and_tda_iterations_train_the_temporal_parts(tmp_path):
    for da in (False, True):
        cfg = nano_cfg(tmp_path / str(da), da=da, epochs=1, freeze_epochs=0)
        cfg.optim.base_lr = 0.01
        tr = Trainer(cfg, device="cpu", sets=sets(), progress=False)
        assert type(tr.actor).__name__ == ("NanoTDAActor" if da else "NanoBaselineActor")
        before = copy.deepcopy(tr.model.state_dict())
        tr.train(log=_quiet)
        after = tr.model.state_dict()
        changed = {k for k in after if not torch.equal(after[k], before[k])}
        assert changed and all(k.startswith(("calibration.", "memory.")) for k in changed)
        assert "memory.gate" in changed and "calibration.6.alpha.weight" in changed
        log = (tmp_path / str(da) / "log.csv").read_text().splitlines()
        assert {"total", "cls", "iou"} <= set(log[0].split(",")) and len(log) == 3
        if da:
            assert {"adv", "d_loss"} <= set(log[0].split(","))
            # one discriminator per stream, as wide as its maps
            assert tr.discs["memory"].patch_embed.in_channels == 32
            assert tr.discs["similarity"].patch_embed.in_channels == 48


def test_one_pass_and_two_passes_are_the_same_step(tmp_path):
    logs = {}
    for joint in (True, False):
        cfg = nano_cfg(tmp_path / str(joint), freeze_epochs=0)
        cfg.da.joint_bn = joint
        cfg.da.target_loss_weight = 0.5
        tr = Trainer(cfg, device="cpu", sets=sets(), progress=False)
        tr._set_mode(0)
        tr._build_optimizer(0)
        logs[joint] = tr.step(_batch(tr, "source"), _batch(tr, "target"))
    assert logs[True].keys() == logs[False].keys() and "target_total" in logs[True]
    for k in logs[True]:
        assert logs[True][k] == pytest.approx(logs[False][k], rel=1e-4, abs=1e-6), k


def test_phases_checkpoints_and_exact_resume(tmp_path):
    def cfg_for(out):
        cfg = nano_cfg(out, epochs=3, iters_per_epoch=1, freeze_epochs=1)
        cfg.nano.train_base = True  # NanoTrack's own parameters join from epoch 2 on, at 0.1x
        return cfg

    init = Trainer(cfg_for(tmp_path / "full"), device="cpu", sets=sets(), progress=False).model.state_dict()
    init = copy.deepcopy(init)
    full = Trainer(cfg_for(tmp_path / "full"), device="cpu", sets=sets(), progress=False)
    full.train(log=_quiet)
    assert [g["name"] for g in full.opt.param_groups] == ["temporal", "base"]
    assert full.opt.param_groups[1]["initial_lr"] == pytest.approx(0.1 * full.opt.param_groups[0]["initial_lr"])
    e1 = torch.load(tmp_path / "full" / "checkpoint_e1.pt", weights_only=True)["model"]
    e2 = torch.load(tmp_path / "full" / "checkpoint_e2.pt", weights_only=True)["model"]
    base = [k for k in init if k.startswith(("backbone.", "head."))]
    assert all(torch.equal(e1[k], init[k]) for k in base)  # epoch 1: the base is frozen
    assert any(not torch.equal(e2[k], e1[k]) for k in base)  # epoch 2: it trains

    part = cfg_for(tmp_path / "part")
    Trainer(part, device="cpu", sets=sets(), progress=False).train(log=_quiet, stop_after=2)
    resumed = Trainer(part, device="cpu", sets=sets(), resume=True, progress=False)
    assert resumed.start_epoch == 2
    resumed.train(log=_quiet)
    a = torch.load(tmp_path / "full" / "last.pt", weights_only=True)
    b = torch.load(tmp_path / "part" / "last.pt", weights_only=True)
    for key in ("model", "discriminators"):
        assert a[key].keys() == b[key].keys()
        for k in a[key]:
            assert torch.equal(a[key][k], b[key][k]), (key, k)

    # model.pt: a TDA-Nano checkpoint of the trained network that records its training
    net, _, meta = load_tdanano(tmp_path / "full" / "model.pt")
    assert net.config == TDANanoConfig(frames=2) and meta["training"]["epoch"] == 3 and meta["training"]["da"]
    c = cfg_for(tmp_path / "full")
    assert meta["training"]["adv_weight"] == c.da.adv_weight and meta["training"]["seed"] == c.seed
    assert all(torch.equal(v, a["model"][k]) for k, v in net.state_dict().items())


def test_pretrained_nanotrack_and_tda_nano_checkpoints(tmp_path):
    torch.manual_seed(1)
    base = NanoTrackNet()
    src = save_nanotrack(tmp_path / "nano.pt", base.state_dict(), {"window_influence": 0.49, "swap_rb": False})
    cfg = nano_cfg(tmp_path / "run", epochs=0)
    cfg.pretrained = str(src)
    tr = Trainer(cfg, device="cpu", progress=False)
    assert not tr.geo.rgb  # the crops' channel order follows the tracker settings of the weights
    path = tr.train(log=_quiet)  # zero epochs: the start as a tracking checkpoint
    net, config, _ = load_tdanano(path)
    assert config == {"window_influence": 0.49, "swap_rb": False}
    assert all(torch.equal(v, net.state_dict()[k]) for k, v in base.state_dict().items())
    # a TDA-Nano checkpoint continues with its own temporal parameters
    cont = TDANanoNet(copy.deepcopy(base), TDANanoConfig(frames=2, memory=16))
    torch.nn.init.normal_(cont.memory.gate)
    cfg2 = nano_cfg(tmp_path / "run2", epochs=0)
    cfg2.nano.model = TDANanoConfig(frames=2)  # the default but for frames: the checkpoint's own applies
    cfg2.pretrained = str(save_tdanano(tmp_path / "tda.pt", cont))
    tr2 = Trainer(cfg2, device="cpu", progress=False)
    assert tr2.model.config.memory == 16 and torch.equal(tr2.model.memory.gate, cont.memory.gate)
    cfg2.pretrained = str(tmp_path / "nothing.pt")
    with pytest.raises(TdaError, match="not found"):
        Trainer(cfg2, device="cpu", progress=False)


# ------------------------------------------------------------------ (e) the real weights

def test_the_real_nanotrack_scores_these_targets_as_trained(shared_dir):
    d = shared_dir / "models" / "nanotrack-v2"
    bb, head = d / "nanotrack_backbone_sim.onnx", d / "nanotrack_head_sim.onnx"
    seqs = shared_dir / "data" / "uav123-mini"
    if not (bb.is_file() and head.is_file() and seqs.is_dir()):
        pytest.skip("NanoTrack v2 ONNX files or uav123-mini missing from shared")
    pytest.importorskip("onnx")
    from tdatrack.data.train_sets import FrameSet
    from tdatrack.models.onnx_import import load_nanotrack_onnx

    net = load_nanotrack_onnx(bb, head).eval()
    geo = NanoGeometry(targets=ALL)
    ds = TrackingSamples([FrameSet(seqs)], geo, 8, num_prev=0, frame_range=20, seed=1,
                         template_aug=AugmentConfig(), search_aug=AugmentConfig(shift=32, scale=0.1))
    b = {k: torch.stack([ds[i][k] for i in range(len(ds))]) for k in ds[0]}
    with torch.no_grad():
        cls, loc = net(b["template"], b["search"][:, -1])
    out = {"cls": cls, "loc": loc}
    losses = nano_tracking_loss(out, b, NanoLossConfig())
    # a trained tracker: positives and negatives told apart, the boxes close (1 - IoU ~0.13)
    assert losses["cls"] < 0.05 and losses["iou"] < 0.25
    # the same targets on a grid one stride off fit much worse: the points are where the tracker has them
    shifted = b["label_loc"].clone()
    shifted[:, 0] += 16
    shifted[:, 2] -= 16
    assert nano_tracking_loss(out, {**b, "label_loc": shifted}, NanoLossConfig())["iou"] > 2 * losses["iou"]
