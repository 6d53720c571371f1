"""benchmarks/mining.py's second generator: every moving object's visible box in a
tdatrack.data.nightsim scene, against a whole-frame composite made here."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np

from tdatrack.data.nightsim import NightScene, NightSimConfig
from tdatrack.data.nightsim.actors import FOREGROUND
from tdatrack.data.nightsim.render import warp_into

ROOT = Path(__file__).resolve().parent.parent


def _bench():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    spec = importlib.util.spec_from_file_location("mining_bench", ROOT / "benchmarks" / "mining.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _share(scene, t, actor):
    """Actor ``actor``'s share of each pixel: every sprite warped onto the whole frame in drawing
    order, that actor's alpha added, everything drawn after it covering it."""
    w, h = scene.size
    out = np.zeros((h, w), np.float32)
    for it in scene.items(t):
        a = warp_into(it.sprite.rgba, np.linalg.inv(it.forward), (0, 0, w, h))[..., 3]
        out *= 1 - a
        if it.actor == actor:
            out += a
    return out


def test_nightsim_boxes_of_every_moving_object():
    bench = _bench()
    scene = NightScene(NightSimConfig(width=256, height=144, frames=12), seed=0, index=2)
    moving = [k for k, a in enumerate(scene.actors) if a.layer != FOREGROUND]
    assert len(moving) >= 3 and moving[0] == 0  # the target first, then the others
    seen = 0
    for t, frame in enumerate(scene.frames()):
        boxes = bench.nightsim_boxes(scene, t, scene.items(t))
        assert len(boxes) == len(moving)
        for k, box in zip(moving, boxes):
            m = _share(scene, t, k) >= 0.5
            if m.sum() < 4:
                assert box is None
                continue
            rows, cols = np.flatnonzero(m.any(1)), np.flatnonzero(m.any(0))
            want = [cols[0], rows[0], cols[-1] - cols[0] + 1, rows[-1] - rows[0] + 1]
            if box is not None:  # hidden only when under 3 % of its unhidden pixels remain
                assert np.abs(np.asarray(box) - want).max() <= 1, (t, k, box, want)
                seen += 1
        if boxes[0] is not None:  # the target's: the generator's own ground truth
            assert np.array_equal(boxes[0], frame.box)
    assert seen >= 2 * 12


def test_sweep_covers_every_axis_and_the_whole_acceptance_box():
    """The issue's grid: misses 0-40 %, three score distributions, 0-3 false positives a frame,
    jitter 0-15 %; the acceptance box (up to 20 %, 1.5, 8 %, uniform scores) written out here."""
    bench = _bench()
    pts = bench.sweep_points("axes")
    keys = [(p["miss"], p["scores"], p["fp"], p["jitter"]) for p in pts]
    assert len(set(keys)) == len(keys)
    box = {(m, "uniform", f, j) for m in (0.0, 0.1, 0.2) for f in (0.0, 1.5) for j in (0.0, 0.08)}
    assert box <= set(keys) and len(box) == 12
    assert {k for k in keys if bench.in_box(dict(zip(("miss", "scores", "fp", "jitter"), k)))} == box
    grid = (0.2, "uniform", 1.5, 0.08)
    for axis, values in enumerate([(0.0, 0.1, 0.2, 0.3, 0.4), ("high", "low", "uniform"), (0.0, 1.5, 3.0),
                                   (0.0, 0.08, 0.15)]):
        for v in values:
            assert tuple(v if i == axis else g for i, g in enumerate(grid)) in keys
    assert (0.4, "uniform", 1.5, 0.08) in keys and not bench.in_box(dict(miss=0.4, scores="uniform", fp=1.5,
                                                                        jitter=0.08))
