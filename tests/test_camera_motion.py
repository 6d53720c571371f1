import cv2
import numpy as np
import pytest
import torch

from helpers import random_net, tiny_config
from tdatrack.config import TrackConfig
from tdatrack.errors import TdaError
from tdatrack.tracking.camera_motion import CameraMotion, move_box
from tdatrack.tracking.tracker import Tracker


def _texture(h=360, w=640, seed=0):
    """A ground of blobs at several scales: corners everywhere, as a street seen from above."""
    rng = np.random.default_rng(seed)
    img = np.zeros((h, w), np.float32)
    for cell in (64, 16, 4):
        small = rng.random((h // cell + 2, w // cell + 2)).astype(np.float32)
        img += cv2.resize(small, (w + 2 * cell, h + 2 * cell), interpolation=cv2.INTER_CUBIC)[cell:cell + h, cell:cell + w]
    img = (img - img.min()) / (img.max() - img.min()) * 200 + 20
    return cv2.cvtColor(img.astype(np.uint8), cv2.COLOR_GRAY2BGR)


def _similarity(angle_deg, scale, tx, ty, centre=(320, 180)):
    m = cv2.getRotationMatrix2D(centre, angle_deg, scale)
    m[:, 2] += (tx, ty)
    return m


def _warp(img, m):
    return cv2.warpAffine(img, m, (img.shape[1], img.shape[0]), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)


@pytest.mark.parametrize("angle, scale, tx, ty", [(0, 1, 9.0, -5.0), (2.0, 1.04, -6.0, 3.0), (-1.5, 0.97, 20.0, 12.0)])
def test_the_estimate_is_the_camera_transform(angle, scale, tx, ty):
    a = _texture()
    m = _similarity(angle, scale, tx, ty)
    b = _warp(a, m)
    cam = CameraMotion()
    cam.reset(a)
    est = cam.update(b, (320, 180, 40, 30))
    assert est is not None
    pts = np.array([[50.0, 40], [600, 50], [320, 180], [100, 330], [590, 320]])
    err = np.linalg.norm((pts @ est[:, :2].T + est[:, 2]) - (pts @ m[:, :2].T + m[:, 2]), axis=1)
    assert err.max() < 0.3, err  # sub-pixel over the whole frame, from 320-px working frames


def test_the_target_moving_on_its_own_does_not_move_the_estimate():
    """A textured patch (the target) jumps while the ground stays: the target's neighbourhood
    is left out, so the camera did not move."""
    a = _texture()
    b = a.copy()
    patch = _texture(60, 60, seed=5)
    a[150:210, 290:350] = patch
    b[150:210, 310:370] = patch  # moved 20 px right
    cam = CameraMotion()
    cam.reset(a)
    est = cam.update(b, (320, 180, 60, 60))
    assert est is not None
    assert np.allclose(est, [[1, 0, 0], [0, 1, 0]], atol=0.02)


def test_no_estimate_without_texture_and_for_a_new_frame_size():
    flat = np.full((200, 300, 3), 90, np.uint8)
    cam = CameraMotion()
    cam.reset(flat)
    assert cam.update(flat) is None  # no corners
    cam.reset(_texture())
    assert cam.update(_texture(200, 300)) is None  # another size: not the same camera stream


def test_the_estimate_is_deterministic():
    a = _texture()
    b = _warp(a, _similarity(1.0, 1.02, 4.0, -7.0))

    def run():
        cam = CameraMotion()
        cam.reset(a)
        return cam.update(b, (300, 200, 30, 30))

    assert np.array_equal(run(), run())


def test_move_box_carries_the_centre_and_scales_the_size():
    m = _similarity(90, 2.0, 0, 0, centre=(0, 0))  # x → -2y, y → 2x after rotation by 90° and x2
    c, s = move_box(m, np.array([10.0, 0.0]), np.array([4.0, 6.0]))
    assert np.allclose(c, [0, -20]) and np.allclose(s, [8, 12])


def test_the_tracker_moves_its_box_with_the_camera():
    """The whole frame shifts by (15, -8) px: with camera_motion the search is centred on the
    shifted box (and, checked, on the unmoved one too); without it, on the old one only."""
    a = _texture(240, 320)
    b = _warp(a, _similarity(0, 1, 15.0, -8.0, centre=(160, 120)))
    net = random_net(tiny_config())
    for on, check, searched in ((True, None, [[175.0, 112.0]]), (True, 0.05, [[175.0, 112.0], [160.0, 120.0]]),
                                (False, 0.05, [[160.0, 120.0]])):
        trk = Tracker(net, TrackConfig(camera_motion=on, camera_motion_check=check, lr=0.0), device="cpu", fast=False)
        trk.init(a, (140, 100, 40, 40))
        seen = []
        real = trk._search

        def spy(image, center, size):
            seen.append(np.array(center))
            return real(image, center, size)

        trk._search = spy
        trk.track(b)
        assert len(seen) == len(searched) and np.allclose(seen, searched, atol=0.3)
        if on:
            assert set(trk.timings) == {"camera", "crop", "network", "post"}
        else:
            assert trk.last["motion"] is None and set(trk.timings) == {"crop", "network", "post"}


@pytest.mark.parametrize("moved, still, keeps", [(0.50, 0.53, "moved"), (0.50, 0.56, "still"), (0.70, 0.20, "moved")])
def test_the_check_keeps_the_unmoved_search_only_when_clearly_better(moved, still, keeps):
    """The unmoved search replaces the moved one when its best penalised score is higher by more
    than camera_motion_check; its box, size and temporal state are then the tracker's."""
    a = _texture(240, 320)
    b = _warp(a, _similarity(0, 1, 15.0, -8.0, centre=(160, 120)))
    trk = Tracker(random_net(tiny_config()), TrackConfig(camera_motion=True, camera_motion_check=0.05), device="cpu",
                  fast=False)
    trk.init(a, (140, 100, 40, 40))
    real = trk._search

    def scored(image, center, size):
        hyp = real(image, center, size)
        hyp.pscore = moved if abs(center[0] - 175.0) < 1 else still
        return hyp

    trk._search = scored
    box, _ = trk.track(b)
    cx = box[0] + box[2] / 2
    assert (trk.last["motion"] is None) == (keeps == "still")
    # the committed state is the chosen search's own: tracking on from it equals a tracker
    # that searched only there
    ref = Tracker(trk.model, TrackConfig(camera_motion=keeps == "moved", camera_motion_check=None), device="cpu",
                  fast=False)
    ref.init(a, (140, 100, 40, 40))
    rbox, _ = ref.track(b)
    assert np.allclose(box, rbox) and cx == pytest.approx(rbox[0] + rbox[2] / 2)
    for x, y in zip(trk.state.tensors(), ref.state.tensors()):
        assert torch.equal(x, y)


def test_a_camera_that_follows_its_target_is_not_compensated():
    """The camera pans with the target: the background streams by 40 px a frame while the target
    stays. Plain compensation moves the box with the background and loses the target; with the
    check the shipped model keeps it."""
    h, w = 240, 480
    ground = _texture(h, w + 1000, seed=3)
    target = np.zeros((36, 28, 3), np.uint8)
    target[:] = (40, 200, 240)
    target[10:26, 8:20] = (250, 250, 250)
    frames = []
    for i in range(25):
        f = ground[:, i * 40:i * 40 + w].copy()
        f[100:136, 220:248] = target
        frames.append(f)
    errs = {}
    for check in (None, 0.05):
        trk = Tracker.from_checkpoint("tda-tiny", device="cpu", camera_motion=True, camera_motion_check=check)
        trk.init(frames[0], (220, 100, 28, 36))
        for f in frames[1:]:
            box, _ = trk.track(f)
        errs[check] = abs(box[0] + box[2] / 2 - 234.0)
    assert errs[0.05] < 5 and errs[None] > 100


def test_camera_motion_switch_values():
    assert TrackConfig(camera_motion=1).camera_motion is True
    with pytest.raises(TdaError, match="camera_motion must be true or false"):
        TrackConfig(camera_motion=0.5)
    with pytest.raises(TdaError, match="camera_motion_check must be"):
        TrackConfig(camera_motion_check=-0.1)
    with pytest.raises(TdaError, match="camera_motion_check must be a number or null, got 'abc'"):
        TrackConfig(camera_motion_check="abc")
    with pytest.raises(TdaError, match="penalty_k must be a number, got None"):
        TrackConfig(penalty_k=None)
    assert TrackConfig(camera_motion_check=None).camera_motion_check is None
    assert TrackConfig(penalty_k=1).penalty_k == 1.0
