"""Trajectory quality of the mining association on synthetic night videos with exact GT.

Scenes come from ``tdatrack.data.synth.Scene`` (night domain, 640x360). The generator writes
GT for its one target only; the distractors are same-kind agents, so their boxes are
computed here from the scene's agents (sprite alpha warped into the frame, minus the tree and
bridge occluders and the agents drawn over it; hidden when fewer than 4 pixels or under 3 % of the unoccluded silhouette
remain — the generator's own rule). This uses the Scene's private helpers
(_agent_affine, _warp_sprite, occ): a benchmark, not library code.

Detectors:
* ``simulated``: GT boxes through the night-detector failure model of
  ``tdatrack.mining.simulated`` (also ``tdatrack mine --detector simulated``), with the
  persistent false positive fixed in the world (a street lamp);
* ``yolox``: the offline backend (YOLOX-Nano, prompt = the scene's kind), when
  $TDATRACK_SHARED/models/yolox-nano is present.

Methods: per-frame detections (no association), the official recipe (IoU-only ByteTrack,
Kalman unused, no post-processing), ours (Kalman + LK points + camera motion + post-processing),
ours without post-processing, without the LK cues, with the full-resolution LK pass, with
sparse chains split, and the association and post-processing the shipped models were mined
with; and one-change ablations of ours (each LK cue alone, the backward LK check of the
background points, post-processing in image coordinates, the former narrower linking gate,
and LK, point-grid and threshold settings that were tried and not kept) that docs/mining.md cites. Metrics: MOTA and IDF1 (motmetrics, IoU ≥ 0.5), ID switches, and the acceptance number:
for every GT object visible in ≥ 20 frames, the best single trajectory's coverage — the
fraction of the object's visible frames it covers at IoU ≥ 0.5.

    pip install motmetrics                 # the benchmark's only extra dependency
    python benchmarks/mining.py            # prints the table, writes benchmarks/results/mining.json
    python benchmarks/figures.py           # renders it into benchmarks/mining.md and docs/mining.md

``--sequences`` and ``--yolox-sequences`` shrink the run (YOLOX on the first N scenes only).

The offline association (``--association offline``, ``tdatrack.mining.offline``) is the
``offline`` row (no gap filling: the association alone) and ``offline-gapfill`` (gaps tracked
forwards and backwards, ``tdatrack.mining.gapfill``, with ``--gapfill``'s tracker). Its
parameters were chosen on scenes 1-40 (``--start 0 --sequences 40``, validation); report on
others (``--start 40``).

An independent detector, one knob per failure (``tdatrack.mining.simulated.NoiseModel``):

    python benchmarks/mining.py --noise miss=0.2,scores=uniform,fp=1.5,jitter=0.08 --methods ours,offline
    python benchmarks/mining.py --sweep --start 40 --sequences 40 --methods ours,offline

``--sweep`` runs it over miss rate 0-40 %, score distribution (high, low, uniform), false
positives 0-3 a frame and jitter 0-15 %, one axis at a time around the grid point (20 %,
uniform, 1.5, 8 %), and every grid point of the acceptance box (up to 20 % misses, 1.5 false
positives a frame and 8 % jitter, uniform scores; ``--sweep full``: the whole grid); it prints per setting the mean and lowest best-trajectory coverage over the
objects, writes ``benchmarks/results/mining_sweep.json`` and, with matplotlib, a plot beside
it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))

from tdatrack.data.synth import Scene, scene_seed  # noqa: E402
from tdatrack.evaluation.compare import bootstrap_interval  # noqa: E402
from tdatrack.evaluation.speed import cpu_model  # noqa: E402
from tdatrack.mining.association import AssociationConfig, Associator, per_frame_tracks  # noqa: E402
from tdatrack.mining.detectors import Detections  # noqa: E402
from tdatrack.mining.gapfill import GapFillConfig, GapFiller  # noqa: E402
from tdatrack.mining.offline import OfflineAssociator, OfflineConfig, source_counts  # noqa: E402
from tdatrack.mining.simulated import NoiseModel, simulate_detections, simulate_noisy  # noqa: E402
from tdatrack.mining.trajectories import PostConfig, postprocess, raw_to_trajectories  # noqa: E402
from tdatrack.provenance import write_result  # noqa: E402

PROMPTS = {"car": "car", "person": "person", "bike": "bicycle"}


# ----------------------------------------------------------------------------- scenes and GT


GT_VERSION = 2


def _frame_boxes(scene, t, agents, occ_alpha):
    """Visible boxes of ``agents`` in frame t: each agent's alpha, minus the occluders and
    every agent drawn after it (the scene draws self.agents in order, then the target)."""
    W, H = scene.size
    order = scene.agents + [scene.target]
    cover = np.zeros((H, W), np.float32)  # coverage by agents drawn later, built back to front
    boxes, wanted = {}, {id(a) for a in agents}
    for agent in reversed(order):
        p = scene.mats[t][:, :2] @ agent.pos[t] + scene.mats[t][:, 2]
        if not (-200 < p[0] < W + 200 and -200 < p[1] < H + 200):
            continue
        sprite, _, Ms = scene._agent_affine(t, agent)
        a, x0, y0 = scene._warp_sprite(Ms, sprite, sprite.rgba[..., 3], (H, W))
        if a is None:
            continue
        sl = (slice(y0, y0 + a.shape[0]), slice(x0, x0 + a.shape[1]))
        if id(agent) in wanted:
            full = int((a > 0.5).sum())
            m = a * (1 - occ_alpha[sl]) * (1 - cover[sl]) > 0.5
            n = int(m.sum())
            if n >= 4 and n >= 0.03 * max(full, 1):
                ys, xs = np.nonzero(m)
                boxes[id(agent)] = np.array([x0 + xs.min(), y0 + ys.min(), xs.max() - xs.min() + 1,
                                             ys.max() - ys.min() + 1], float)
        cover[sl] = np.maximum(cover[sl], a)
    return [boxes.get(id(a)) for a in agents]


def render_cached(cache: Path, index: int, seed: int, frames: int, size) -> dict:
    """Night frames as JPEGs + all same-kind objects' GT (T, n_obj, 4) xywh, NaN when hidden."""
    folder = cache / f"seq{index + 1:03d}"
    meta_path = folder / "gt.json"
    if meta_path.is_file():
        meta = json.loads(meta_path.read_text())
        if (meta["frames"], meta["size"], meta["seed"], meta.get("gt_version")) == (frames, list(size), seed, GT_VERSION):
            meta["gt"] = np.array(meta["gt"], float)
            meta["folder"] = folder
            return meta
    folder.mkdir(parents=True, exist_ok=True)
    scene = Scene(scene_seed(seed, index), frames, size)
    agents = [a for a in scene.agents if a.kind == scene.kind]
    W, H = scene.size
    gt = np.full((frames, len(agents) + 1, 4), np.nan)
    for t in range(frames):
        f = scene.render(t, ("night",))
        cv2.imwrite(str(folder / f"{t + 1:06d}.jpg"), f.images["night"], [cv2.IMWRITE_JPEG_QUALITY, 72])
        gt[t, 0] = f.box
        occ = cv2.warpAffine(scene.occ, scene.mats[t], (W, H), flags=cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_CONSTANT)[..., 3].astype(np.float32) / 255.0
        for j, b in enumerate(_frame_boxes(scene, t, agents, occ), 1):
            if b is not None:
                gt[t, j] = b
    # a persistent false positive fixed in the world (a lamp by the road), for the simulator
    lamp = scene.target.pos[frames // 2] + scene.rng.normal(0, 40 * scene.k, 2)
    lamp_img = [(scene.mats[t][:, :2] @ lamp + scene.mats[t][:, 2]).tolist() for t in range(frames)]
    meta = {"gt_version": GT_VERSION, "kind": scene.kind, "frames": frames, "size": list(size), "seed": seed, "gt": gt.tolist(),
            "lamp": lamp_img, "k": float(scene.k)}
    meta_path.write_text(json.dumps(meta))
    meta["gt"], meta["folder"] = gt, folder
    return meta


NIGHTSIM_GT_VERSION = 1


def nightsim_boxes(scene, t: int, items) -> list:
    """Visible boxes of every moving object (the target first, then the other actors not in
    the foreground layer) in frame t of a :class:`tdatrack.data.nightsim.NightScene`: each
    one's matte (its alpha times what is drawn over it, the generator's own compositing with
    that actor as the target), the extent of its pixels of share >= 0.5; hidden (None) when
    fewer than 4 pixels or under 3 % of its unhidden pixels remain (the rule of the synth
    scenes above). Uses the scene's private helpers (_composite, box_of): a benchmark."""
    import dataclasses

    from tdatrack.data.nightsim.actors import FOREGROUND

    W, H = scene.size
    out = []
    for ai, actor in enumerate(scene.actors):
        if actor.layer == FOREGROUND:
            continue
        its = [dataclasses.replace(it, target=(it.actor == ai)) for it in items]
        k0 = next((k for k, it in enumerate(its) if it.target and it.roi is not None), None)
        if k0 is None:  # nothing of it in view
            out.append(None)
            continue
        # what is drawn before it only darkens a matte that is still 0: start at its first part
        share, alone, union, _ = scene._composite(t, its[k0:], np.zeros((H, W), np.float32), matte=True)
        box, n = scene.box_of(share, union)
        _, solo = scene.box_of(alone, union)
        out.append(box if n >= 4 and n >= 0.03 * max(solo, 1) else None)
    return out


def render_nightsim_cached(cache: Path, index: int, seed: int, frames: int, size) -> dict:
    """Scene ``index`` of the second generator (:mod:`tdatrack.data.nightsim`, procedural
    grounds, its default settings at ``size`` and ``frames``): JPEG frames (the scene's own
    quality) + every moving object's GT (T, n_obj, 4) xywh, NaN when hidden, the target first."""
    from tdatrack.data.nightsim import NightScene, NightSimConfig

    folder = cache / "nightsim" / f"seq{index + 1:03d}"
    meta_path = folder / "gt.json"
    if meta_path.is_file():
        meta = json.loads(meta_path.read_text())
        if (meta["frames"], meta["size"], meta["seed"], meta.get("gt_version")) == (
                frames, list(size), seed, NIGHTSIM_GT_VERSION):
            meta["gt"] = np.array(meta["gt"], float)
            meta["folder"] = folder
            return meta
    folder.mkdir(parents=True, exist_ok=True)
    scene = NightScene(NightSimConfig(width=size[0], height=size[1], frames=frames), seed, index)
    rows = []
    for t, fr in enumerate(scene.frames()):
        cv2.imwrite(str(folder / f"{t + 1:06d}.jpg"), fr.image, [cv2.IMWRITE_JPEG_QUALITY, scene.jpeg_quality])
        rows.append([np.full(4, np.nan) if b is None else b for b in nightsim_boxes(scene, t, scene.items(t))])
    gt = np.array(rows, float)
    meta = {"gt_version": NIGHTSIM_GT_VERSION, "generator": "nightsim", "kind": "nightsim:" + scene.info["kind"],
            "frames": frames, "size": list(size), "seed": seed, "gt": gt.tolist(), "lamp": None,
            "info": {k: scene.info[k] for k in ("kind", "distractors", "ground", "camera")}}
    meta_path.write_text(json.dumps(meta, default=str))
    meta["gt"], meta["folder"] = gt, folder
    return meta


GENERATORS = ("synth", "nightsim")


def render_scenes(generator: str, cache: Path, start: int, count: int, seed: int, frames: int, size) -> list[dict]:
    """Scenes start+1 .. start+count of ``generator`` (synth, nightsim or both: synth's then
    nightsim's), each meta tagged with its generator."""
    gens = GENERATORS if generator == "both" else (generator,)
    out = []
    for g in gens:
        render = render_cached if g == "synth" else render_nightsim_cached
        for i in range(start, start + count):
            m = render(cache, i, seed, frames, size)
            m["generator"], m["index"] = g, i
            out.append(m)
    return out


# ----------------------------------------------------------------------------- simulated detector


def simulate(meta: dict, rng: np.random.Generator) -> list[Detections]:
    lamp = None if meta.get("lamp") is None else np.asarray(meta["lamp"], float)
    return simulate_detections(meta["gt"], tuple(meta["size"]), rng, lamp=lamp)


def scene_rng_key(seed: int, meta: dict, stream: int) -> list[int]:
    """The detector's random stream of a scene: (seed, scene index, stream), nightsim's with a
    fourth entry (synth's keys are those of the earlier results)."""
    key = [seed, int(meta["index"]), stream]
    return key + [1] if meta.get("generator", "synth") == "nightsim" else key


def simulate_independent(meta: dict, rng: np.random.Generator, noise: NoiseModel) -> list[Detections]:
    return simulate_noisy(meta["gt"], tuple(meta["size"]), rng, noise)


def parse_noise(text: str) -> NoiseModel:
    """``miss=0.2,scores=uniform,fp=1.5,jitter=0.08`` → a NoiseModel (unnamed knobs: its defaults)."""
    kw = {}
    for part in filter(None, (x.strip() for x in text.split(","))):
        k, _, v = part.partition("=")
        kw[k.strip()] = v.strip() if k.strip() == "scores" else float(v)
    return NoiseModel(**kw)


def yolox_detections(meta: dict, detector) -> tuple[list[Detections], float]:
    files = sorted(meta["folder"].glob("*.jpg"))
    dets, t0 = [], time.perf_counter()
    for f in files:
        dets.append(detector.detect(cv2.imread(str(f))))
    return dets, len(files) / (time.perf_counter() - t0)


# ----------------------------------------------------------------------------- metrics


def _iou(a, b):
    x1, y1 = max(a[0], b[0]), max(a[1], b[1])
    x2, y2 = min(a[0] + a[2], b[0] + b[2]), min(a[1] + a[3], b[1] + b[3])
    inter = max(0.0, x2 - x1) * max(0.0, y2 - y1)
    u = a[2] * a[3] + b[2] * b[3] - inter
    return inter / u if u > 0 else 0.0


def evaluate(gt: np.ndarray, trajs) -> dict:
    import motmetrics as mm

    T, n, _ = gt.shape
    hyp = [dict() for _ in range(T)]
    for tr in trajs:
        for f, b in zip(tr.frames, tr.boxes):
            hyp[int(f)][tr.track_id] = b
    acc = mm.MOTAccumulator(auto_id=True)
    cover = np.zeros((n, len(trajs)))
    tid_index = {tr.track_id: k for k, tr in enumerate(trajs)}
    visible = np.isfinite(gt[..., 0])
    for t in range(T):
        oids = np.flatnonzero(visible[t])
        hids = list(hyp[t])
        d = np.full((len(oids), len(hids)), np.nan)
        for a, o in enumerate(oids):
            for c, h in enumerate(hids):
                v = _iou(gt[t, o], hyp[t][h])
                if v >= 0.5:
                    d[a, c] = 1 - v
                    cover[o, tid_index[h]] += 1
        acc.update(oids.tolist(), hids, d)
    mh = mm.metrics.create()
    s = mh.compute(acc, metrics=["mota", "idf1", "num_switches", "recall", "precision"], name="x")
    counts = visible.sum(0)
    objs = np.flatnonzero(counts >= 20)
    best = cover[objs].max(1) / counts[objs] if len(trajs) and len(objs) else np.zeros(len(objs))
    tgt = cover[0].max() / counts[0] if len(trajs) and counts[0] else 0.0
    return {"mota": float(s["mota"].iloc[0]), "idf1": float(s["idf1"].iloc[0]),
            "idsw": int(s["num_switches"].iloc[0]), "coverage": best.tolist(), "target_coverage": float(tgt),
            "trajectories": len(trajs)}


# ----------------------------------------------------------------------------- methods


# (key, label, spec): the key names the row in benchmarks/results/mining.json (the renderers of
# benchmarks/render_mining.py pick rows by it), the label is the table's
METHODS = [
    ("per-frame", "per-frame detections (no association)", None),
    ("official", "official recipe (IoU ByteTrack, Kalman unused)", lambda: (AssociationConfig.official(),
                                                                          PostConfig.none(), False)),
    ("ours-no-post", "ours without post-processing", lambda: (AssociationConfig(), PostConfig.none(), True)),
    ("fast", "ours without LK points / camera motion (--association fast)",
     lambda: (AssociationConfig(use_points=False, camera_motion=False), PostConfig(), False)),
    ("shipped", "the shipped models' mining (--association full-lk --legacy-post --max-gap 20 --extrapolate 0)",
     lambda: (AssociationConfig.full_lk(), PostConfig.legacy(max_gap=20, extrapolate=0), True)),
    ("full-lk", "ours, full LK pass (--association full-lk)", lambda: (AssociationConfig.full_lk(), PostConfig(), True)),
    ("split-sparse", "ours, sparse chains split (PostConfig(split_sparse=True))",
     lambda: (AssociationConfig(), PostConfig(split_sparse=True), True)),
    ("ours", "ours", lambda: (AssociationConfig(), PostConfig(), True)),
    # one-change ablations of ours
    ("points-only", "ours, LK points without camera motion (camera_motion=False)",
     lambda: (AssociationConfig(camera_motion=False), PostConfig(), True)),
    ("camera-only", "ours, camera motion without LK points (use_points=False)",
     lambda: (AssociationConfig(use_points=False), PostConfig(), True)),
    ("camera-fb", "ours + backward LK check of the background points (camera_fb_check=True)",
     lambda: (AssociationConfig(camera_fb_check=True), PostConfig(), True)),
    ("image-coords", "ours, post-processing in image coordinates (PostConfig(stabilise=False))",
     lambda: (AssociationConfig(), PostConfig(stabilise=False), True)),
    ("narrow-gate", "ours, the former linking gate (PostConfig(link_distance=1.0, link_growth=0.05))",
     lambda: (AssociationConfig(), PostConfig(link_distance=1.0, link_growth=0.05), True)),
    ("lk-levels-1", "ours, one pyramid level (lk_levels=1)", lambda: (AssociationConfig(lk_levels=1), PostConfig(), True)),
    ("lk-window-7", "ours, 7x7 LK windows (lk_window=7)", lambda: (AssociationConfig(lk_window=7), PostConfig(), True)),
    ("linear-resize", "ours, linear downscaling for LK (flow_resize='linear')",
     lambda: (AssociationConfig(flow_resize="linear"), PostConfig(), True)),
    ("grid-2", "ours, 2x2 points a track (grid=2)", lambda: (AssociationConfig(grid=2), PostConfig(), True)),
    ("camera-grid-6x4", "ours, 6x4 background points (camera_grid=(6, 4))",
     lambda: (AssociationConfig(camera_grid=(6, 4)), PostConfig(), True)),
    ("high-thresh-0.40", "ours, high_thresh=0.40 (the official recipe's first-stage threshold)",
     lambda: (AssociationConfig(high_thresh=0.40), PostConfig(), True)),
    # the offline association (tdatrack.mining.offline)
    ("offline", "offline association (--association offline --gapfill none)", lambda: OfflineSpec(OfflineConfig())),
    ("offline-no-appearance", "offline association without appearance (motion only)",
     lambda: OfflineSpec(OfflineConfig(), images=False)),
    ("offline-gapfill", "offline association + gap filling (--association offline)",
     lambda: OfflineSpec(OfflineConfig(), gapfill=GAPFILL)),
    # the defaults before the last change, the longer link gap (measured beside them)
    ("offline-gapfill-before", "offline + gap filling, before the longer link gap (link_gap=60)",
     lambda: OfflineSpec(OfflineConfig(link_gap=60), gapfill=GAPFILL)),
]


class OfflineSpec:
    """A method row of the offline association: its config, whether it sees the frames
    (appearance), and the gap filler's config (None: no gap filling)."""

    def __init__(self, config: OfflineConfig, images: bool = True, gapfill: GapFillConfig | None = None):
        self.config, self.images, self.gapfill = config, images, gapfill


GAPFILL = GapFillConfig()  # --gapfill sets its tracker
_FILLERS: dict = {}
GAP_STATS: dict = {}  # method key -> [GapFillStats] (gap filling speed and trusted frames)


def methods():
    """label -> (AssociationConfig, PostConfig, uses the images) or None (per-frame detections)."""
    return {label: make() if make else None for _, label, make in METHODS}


def run_method(spec, dets, meta, frames_cache, key=None):
    if isinstance(spec, OfflineSpec):
        a = OfflineAssociator(spec.config)
        t0 = time.perf_counter()
        for t, d in enumerate(dets):
            a.update(d, frames_cache[t] if spec.images else None)
        trajs = a.trajectories(tuple(meta["size"]), len(dets))
        dt = time.perf_counter() - t0
        if spec.gapfill is not None:
            gk = (spec.gapfill.tracker, spec.gapfill.model_dir)
            if gk not in _FILLERS:
                _FILLERS[gk] = GapFiller(spec.gapfill)
            st = _FILLERS[gk].fill(trajs, enumerate(frames_cache))
            GAP_STATS.setdefault(key, []).append((st, source_counts(trajs)))
        return trajs, len(dets) / dt
    if spec is None:
        return raw_to_trajectories(per_frame_tracks(dets, 0.45)), 0.0
    cfg, post, images = spec
    a = Associator(cfg)
    t0 = time.perf_counter()
    for t, d in enumerate(dets):
        a.update(d, frames_cache[t] if images else None)
    dt = time.perf_counter() - t0
    return postprocess(a.finish(), tuple(meta["size"]), post, a.camera, a.leftovers), len(dets) / dt


def _machine() -> str:
    """CPU model, cores and the OpenCV build: the rendered scenes (and so the GT) and LK's
    rounding differ between OpenCV releases, the speeds between machines."""
    return f"{cpu_model()}, {os.cpu_count()} cores, OpenCV {cv2.__version__}"


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sequences", type=int, default=120)
    p.add_argument("--frames", type=int, default=150)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--cache", default=os.environ.get("TDATRACK_MINING_CACHE", "/tmp/tdatrack-mining-bench"))
    p.add_argument("--out", default=str(HERE / "results" / "mining.json"), help="the result file")
    p.add_argument("--no-yolox", action="store_true")
    p.add_argument("--yolox-sequences", type=int, default=None,
                   help="run YOLOX on the first N scenes only (default: all); it is the slow part on a CPU")
    p.add_argument("--start", type=int, default=0, help="index of the first scene (default 0: scene 1)")
    p.add_argument("--generator", choices=["synth", "nightsim", "both"], default="synth",
                   help="the scenes: tdatrack synth's night domain (tdatrack.data.synth), the second, "
                        "independent generator (tdatrack.data.nightsim, procedural grounds), or both")
    p.add_argument("--methods", default=None, help="comma-separated method keys (default: all)")
    p.add_argument("--noise", default=None,
                   help="the simulated detector is the independent NoiseModel with these knobs "
                        "(e.g. miss=0.2,scores=uniform,fp=1.5,jitter=0.08) instead of the night failure model")
    p.add_argument("--sweep", nargs="?", const="axes", choices=["axes", "full"], default=None,
                   help="sweep the independent detector's knobs (axes: one at a time around the grid point, "
                        "and the acceptance box's corners; full: the whole grid); writes mining_sweep.json")
    p.add_argument("--no-plot", action="store_true", help="--sweep: no PNG beside the result")
    p.add_argument("--gapfill", default="ncc", help="offline-gapfill's tracker (ncc, kcf, csrt, mil, nanotrack, nanotrack-cv)")
    p.add_argument("--gapfill-model", default=None,
                   help="NanoTrack's ONNX folder (default: $TDATRACK_SHARED/models/nanotrack-v2 when present)")
    args = p.parse_args(argv)
    shared = Path(os.environ.get("TDATRACK_SHARED", HERE.parent.parent / "shared"))
    GAPFILL.tracker = args.gapfill
    GAPFILL.model_dir = args.gapfill_model or (str(shared / "models" / "nanotrack-v2")
                                               if (shared / "models" / "nanotrack-v2").is_dir() else None)
    if args.methods:
        keys = [k.strip() for k in args.methods.split(",") if k.strip()]
        known = {k for k, _, _ in METHODS}
        bad = [k for k in keys if k not in known]
        if bad:
            p.error(f"unknown methods {bad} (known: {', '.join(sorted(known))})")
        METHODS[:] = [m for m in METHODS if m[0] in keys]
    if args.sweep:
        return sweep(args, argv)
    size = (640, 360)
    cache = Path(args.cache)
    t0 = time.time()
    metas = render_scenes(args.generator, cache, args.start, args.sequences, args.seed, args.frames, size)
    print(f"scenes ready in {time.time() - t0:.0f} s: " + ", ".join(
        f"{m['generator']}/{m['folder'].name} {m['kind']} ({int(np.isfinite(m['gt'][..., 0]).any(0).sum())} objects)"
        for m in metas))

    # detector name -> (detections of a scene, the scenes it runs on); nightsim's rows are
    # prefixed with the generator's name
    detectors = {}
    for g in (GENERATORS if args.generator == "both" else (args.generator,)):
        ms = [m for m in metas if m["generator"] == g]
        prefix = "" if g == "synth" else f"{g} "
        if args.noise:
            noise = parse_noise(args.noise)
            detectors[prefix + "independent"] = (lambda m: (simulate_independent(
                m, np.random.default_rng(scene_rng_key(args.seed, m, 13)), noise), None), ms)
        else:
            detectors[prefix + "simulated"] = (lambda m: (simulate(
                m, np.random.default_rng(scene_rng_key(args.seed, m, 11))), None), ms)
    synth_metas = [m for m in metas if m["generator"] == "synth"]
    onnx = shared / "models" / "yolox-nano" / "yolox_nano.onnx"
    if onnx.is_file() and not args.no_yolox and synth_metas:
        from tdatrack.mining.detectors import YoloxDetector
        from tdatrack.mining.prompts import parse_prompt

        yx = {}

        def run_yolox(m):
            kind = m["kind"]
            if kind not in yx:
                yx[kind] = YoloxDetector(parse_prompt(PROMPTS[kind]), weights=onnx, score_threshold=0.02)
            return yolox_detections(m, yx[kind])

        detectors["yolox (offline)"] = (run_yolox, synth_metas if args.yolox_sequences is None
                                        else synth_metas[:args.yolox_sequences])

    t_run = time.time()
    labels = {label: key for key, label, _ in METHODS}
    rows, speeds, det_fps, recall, per_target, scenes_run = [], {}, {}, {}, {}, {}
    for dname, (make, run) in detectors.items():
        results = {name: [] for name in methods()}
        hit = total = 0
        scenes_run[dname] = len(run)
        for m in run:
            dets, fps = make(m)
            if fps:
                det_fps.setdefault(dname, []).append(fps)
            for t, d in enumerate(dets):  # detector recall at IoU 0.5, any score
                xywh = np.concatenate([d.boxes[:, :2], d.boxes[:, 2:] - d.boxes[:, :2]], 1)
                for g in m["gt"][t]:
                    if np.isfinite(g[0]):
                        total += 1
                        hit += any(_iou(g, b) >= 0.5 for b in xywh)
            frames_cache = [cv2.imread(str(f)) for f in sorted(m["folder"].glob("*.jpg"))]
            for name, spec in methods().items():
                trajs, sp = run_method(spec, dets, m, frames_cache, labels[name])
                r = evaluate(m["gt"], trajs)
                results[name].append(r)
                if sp:
                    speeds.setdefault(name, []).append(sp)
        recall[dname] = hit / max(total, 1)
        main_label = next((label for label, key in labels.items() if key == "ours"), next(iter(results)))
        per_target[dname] = [r["target_coverage"] for r in results[main_label]]
        for name, rs in results.items():
            cov = np.concatenate([r["coverage"] for r in rs])
            rows.append({"detector": dname, "method": labels[name], "label": name, "scenes": len(rs),
                         "mota": float(np.mean([r["mota"] for r in rs])),
                         "idf1": float(np.mean([r["idf1"] for r in rs])),
                         "id_switches": int(sum(r["idsw"] for r in rs)),
                         "coverage": float(np.mean(cov)), "covered_90": float(np.mean(cov >= 0.9)),
                         "coverage_min": float(np.min(cov)) if len(cov) else 0.0,
                         "covered_80": float(np.mean(cov >= 0.8)),
                         "target_coverage": float(np.mean([r["target_coverage"] for r in rs])),
                         "trajectories": int(sum(r["trajectories"] for r in rs))})
    n_obj = sum(int((np.isfinite(m["gt"][..., 0]).sum(0) >= 20).sum()) for m in metas)
    header = ("| detector | association | MOTA | IDF1 | ID sw. | best-trajectory coverage (mean) | "
              "objects covered ≥ 90 % | target coverage | trajectories |")
    lines = [header, "|" + "---|" * 9]
    for r in rows:
        lines.append(f"| {r['detector']} | {r['label']} | {r['mota']:.3f} | {r['idf1']:.3f} | {r['id_switches']} | "
                     f"{r['coverage']:.1%} | {r['covered_90']:.0%} | {r['target_coverage']:.1%} | "
                     f"{r['trajectories']} |")
    print("\n".join(lines))
    # 95 % bootstrap interval of the mean over scenes: one scene's target lost or kept moves a
    # 40-scene mean by 1-2 points, so the headline is read with its spread
    targets = {}
    for k, vs in per_target.items():
        lo, hi = bootstrap_interval(vs)
        targets[k] = {"per_scene": vs, "mean": float(np.mean(vs)), "interval_95": [lo, hi], "lowest": float(min(vs)),
                      "at_90": int(sum(v >= 0.9 for v in vs)), "scenes": len(vs), "median": float(np.median(vs))}
        print(f"target coverage of ours, {k}: mean {np.mean(vs):.1%}, 95 % bootstrap interval {lo:.1%}–{hi:.1%}, "
              f"lowest {min(vs):.1%}, {targets[k]['at_90']} of {len(vs)} scenes at ≥ 90 %, "
              f"median {np.median(vs):.1%}")
    speed = {labels[k]: float(np.mean(v)) for k, v in speeds.items()}
    dfps = {k: float(np.mean(v)) for k, v in det_fps.items()}
    print("detector recall (IoU ≥ 0.5, any score): " + ", ".join(f"{k} {v:.0%}" for k, v in recall.items()))
    print(f"association speed ({_machine()}): " + ", ".join(f"{k}: {v:.0f} frames/s" for k, v in speed.items()))
    print("detector speed: " + (", ".join(f"{k}: {v:.1f} frames/s" for k, v in dfps.items()) or "n/a"))
    figures = {
        "settings": {"seed": args.seed, "sequences": args.sequences, "frames": args.frames, "size": list(size),
                     "scenes_per_detector": scenes_run, "objects": n_obj, "yolox_prompts": PROMPTS,
                     "yolox_score_threshold": 0.02, "opencv": cv2.__version__},
        "kinds": {(m["folder"].name if m["generator"] == "synth" else f"{m['generator']}/{m['folder'].name}"): m["kind"]
                  for m in metas},
        "methods": {key: label for key, label, _ in METHODS},
        "rows": rows, "target": targets, "recall": recall,
        "association_fps": speed, "detector_fps": dfps,
        "seconds": {"scenes": round(t_run - t0), "evaluation": round(time.time() - t_run)},
    }
    if args.generator != "synth":
        figures["settings"]["generator"] = args.generator
    if args.start or args.noise:
        figures["settings"].update(start=args.start, noise=parse_noise(args.noise).describe() if args.noise else None)
    if GAP_STATS:
        figures["gapfill"] = gapfill_summary()
        for k, v in figures["gapfill"].items():
            print(f"gap filling, {k}: {v}")
    out = write_result(args.out, figures, argv=["python", "benchmarks/mining.py", *argv])
    print(f"wrote {out} (python benchmarks/figures.py renders it into the documents)")


def gapfill_summary() -> dict:
    """Gap filling per method row: tracker, frames/s per object, frames by provenance, trusted."""
    out = {}
    for key, items in GAP_STATS.items():
        frames = sum(st.frames for st, _ in items)
        secs = sum(st.seconds for st, _ in items)
        counts = {}
        for _, c in items:
            for k, v in c.items():
                counts[k] = counts.get(k, 0) + v
        out[key] = {"tracker": items[0][0].tracker, "gaps": sum(st.gaps for st, _ in items), "gap_frames": frames,
                    "tracked": sum(st.tracked for st, _ in items),
                    "fps_per_object": round(frames / secs, 1) if secs > 0 else None,
                    "frames_by_source": counts,
                    "trusted": counts.get("detected", 0) + counts.get("tracked", 0)}
    return out


# ----------------------------------------------------------------------------- the sweep

GRID_POINT = {"miss": 0.2, "scores": "uniform", "fp": 1.5, "jitter": 0.08}
AXES = {"miss": [0.0, 0.1, 0.2, 0.3, 0.4], "scores": ["high", "low", "uniform"], "fp": [0.0, 1.5, 3.0],
        "jitter": [0.0, 0.08, 0.15]}


def sweep_points(kind: str) -> list[dict]:
    """The settings of a sweep: one axis at a time around the grid point plus the acceptance box's
    corners (``axes``), or the whole grid (``full``)."""
    if kind == "full":
        import itertools

        return [dict(zip(AXES, v)) for v in itertools.product(*AXES.values())]
    pts = [dict(GRID_POINT)]
    for k, vs in AXES.items():
        for v in vs:
            p = dict(GRID_POINT, **{k: v})
            if p not in pts:
                pts.append(p)
    # the acceptance box (up to 20 % misses, 1.5 FP, 8 % jitter, uniform scores): every grid
    # point in it, and its corner with low scores
    for p in [*in_box_points(), {"miss": 0.2, "scores": "low", "fp": 1.5, "jitter": 0.08}]:
        if p not in pts:
            pts.append(p)
    return pts


def in_box_points() -> list[dict]:
    """The grid points of the acceptance box: misses, false positives and jitter up to the grid
    point's (20 %, 1.5 a frame, 8 %), scores uniform."""
    return [{"miss": m, "scores": "uniform", "fp": f, "jitter": j} for m in AXES["miss"] if m <= GRID_POINT["miss"]
            for f in AXES["fp"] if f <= GRID_POINT["fp"] for j in AXES["jitter"] if j <= GRID_POINT["jitter"]]


def in_box(p: dict) -> bool:
    return p in in_box_points()


def sweep(args, argv) -> None:
    size = (640, 360)
    cache = Path(args.cache)
    metas = render_scenes(args.generator, cache, args.start, args.sequences, args.seed, args.frames, size)
    gens = list(dict.fromkeys(m["generator"] for m in metas))
    specs = methods()
    labels = {label: key for key, label, _ in METHODS}
    points = sweep_points(args.sweep)
    res = {(g, n, labels[m]): [] for g in gens for n in range(len(points)) for m in specs}
    per_obj = {k: [] for k in res}
    speed = {k: [] for k in res}
    t0 = time.time()
    for m in metas:  # each scene's frames read once, for every setting
        g = m["generator"]
        frames = [cv2.imread(str(f)) for f in sorted(m["folder"].glob("*.jpg"))]
        for n, p in enumerate(points):
            dets = simulate_independent(m, np.random.default_rng(scene_rng_key(args.seed, m, 13)), NoiseModel(**p))
            for name, spec in specs.items():
                trajs, sp = run_method(spec, dets, m, frames, labels[name])
                r = evaluate(m["gt"], trajs)
                res[g, n, labels[name]].append(r)
                per_obj[g, n, labels[name]] += [(m["folder"].name, k, c) for k, c in enumerate(r["coverage"])]
                if sp:
                    speed[g, n, labels[name]].append(sp)
        print(f"{g}/{m['folder'].name} done ({time.time() - t0:.0f} s)", flush=True)
    rows = []
    for (g, n, key), rs in res.items():
        p = points[n]
        cov = np.array([c for _, _, c in per_obj[g, n, key]])
        worst = min(per_obj[g, n, key], key=lambda x: x[2]) if per_obj[g, n, key] else None
        rows.append({"generator": g, "setting": p, "in_box": in_box(p), "method": key, "scenes": len(rs),
                     "objects": len(cov),
                     "coverage_mean": float(cov.mean()) if len(cov) else 0.0,
                     "coverage_min": float(cov.min()) if len(cov) else 0.0,
                     "covered_80": float(np.mean(cov >= 0.8)) if len(cov) else 0.0,
                     "covered_90": float(np.mean(cov >= 0.9)) if len(cov) else 0.0,
                     "below_80": int(np.sum(cov < 0.8)),
                     "target_coverage": float(np.mean([r["target_coverage"] for r in rs])),
                     "worst": list(worst[:2]) if worst else None,
                     "mota": float(np.mean([r["mota"] for r in rs])),
                     "idf1": float(np.mean([r["idf1"] for r in rs])),
                     "per_object": [round(c, 4) for c in cov.tolist()],
                     "objects_index": [[sq, k] for sq, k, _ in per_obj[g, n, key]],
                     "fps": float(np.mean(speed[g, n, key])) if speed[g, n, key] else None})
        r = rows[-1]
        print(f"{g:8s} miss {p['miss']:.0%} scores {p['scores']:7s} fp {p['fp']:.1f} jitter {p['jitter']:.0%} | "
              f"{key:22s} mean {r['coverage_mean']:.3f} min {r['coverage_min']:.3f} "
              f"≥0.8 {r['covered_80']:.0%} target {r['target_coverage']:.3f} MOTA {r['mota']:.3f}", flush=True)
    keys = [labels[m] for m in specs]
    lines = ["| generator | miss | scores | FP/frame | jitter | " + " | ".join(f"{k}: mean / min (< 0.8)" for k in keys)
             + " |", "|" + "---|" * (5 + len(keys))]
    for g in gens:
        for p in points:
            cells = []
            for k in keys:
                r = next(r for r in rows if r["generator"] == g and r["setting"] == p and r["method"] == k)
                cells.append(f"{r['coverage_mean']:.3f} / {r['coverage_min']:.3f} ({r['below_80']})")
            lines.append(f"| {g} | {p['miss']:.0%} | {p['scores']} | {p['fp']:g} | {p['jitter']:.0%} | "
                         + " | ".join(cells) + " |")
    print("\n".join(lines))
    out = Path(args.out if args.out != str(HERE / "results" / "mining.json") else HERE / "results" / "mining_sweep.json")
    figures = {"settings": {"seed": args.seed, "start": args.start, "sequences": args.sequences, "frames": args.frames,
                            "size": list(size), "sweep": args.sweep, "grid_point": GRID_POINT, "axes": AXES,
                            "generators": gens, "opencv": cv2.__version__, "machine": _machine(),
                            "gapfill": GAPFILL.tracker},
               "methods": {key: label for key, label, _ in METHODS}, "rows": rows, "table": lines,
               "objects": {g: sum(int((np.isfinite(m["gt"][..., 0]).sum(0) >= 20).sum()) for m in metas
                                  if m["generator"] == g) for g in gens},
               "seconds": round(time.time() - t0)}
    # the acceptance test: over the box's grid points, the lowest mean and the lowest single
    # object's coverage, per generator and method (pass: mean >= 0.90 and every object >= 0.80)
    accept = {}
    for g in gens:
        for k in keys:
            box = [r for r in rows if r["generator"] == g and r["method"] == k and r["in_box"]]
            if box:
                lo_mean = min(box, key=lambda r: r["coverage_mean"])
                lo_min = min(box, key=lambda r: r["coverage_min"])
                accept.setdefault(g, {})[k] = {
                    "points": len(box), "lowest_mean": lo_mean["coverage_mean"], "lowest_mean_at": lo_mean["setting"],
                    "lowest_object": lo_min["coverage_min"], "lowest_object_at": lo_min["setting"],
                    "lowest_object_is": lo_min["worst"], "objects_below_80": sum(r["below_80"] for r in box),
                    "passes": lo_mean["coverage_mean"] >= 0.9 and lo_min["coverage_min"] >= 0.8}
                print(f"acceptance box, {g}, {k}: {len(box)} points, lowest mean {lo_mean['coverage_mean']:.3f}, "
                      f"lowest object {lo_min['coverage_min']:.3f} ({lo_min['worst']}): "
                      + ("pass" if accept[g][k]["passes"] else "FAIL"))
    figures["acceptance"] = accept
    if GAP_STATS:
        figures["gapfill"] = gapfill_summary()
    # the plot goes beside the documents that show it: docs/img/mining-sweep[-...].png
    plot = HERE.parent / "docs" / "img" / (out.stem.replace("_", "-") + ".png")
    if not args.no_plot and plot_sweep(rows, keys, gens, plot):
        figures["plot"] = str(plot.relative_to(HERE.parent))
    written = write_result(out, figures, argv=["python", "benchmarks/mining.py", *argv])
    print(f"wrote {written}")


def plot_sweep(rows, keys, gens, path: Path) -> None:
    """Mean and lowest coverage along each axis (the others at the grid point): one panel an
    axis, one row of panels a generator; a small PNG."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plot")
        return False
    fig, axes = plt.subplots(len(gens), len(AXES), figsize=(2.6 * len(AXES), 2.3 * len(gens)), sharey=True,
                             squeeze=False)
    for gi, g in enumerate(gens):
        for ax, (name, values) in zip(axes[gi], AXES.items()):
            for k in keys:
                mean, low = [], []
                for v in values:
                    p = dict(GRID_POINT, **{name: v})
                    r = next((r for r in rows if r["generator"] == g and r["setting"] == p and r["method"] == k), None)
                    mean.append(r["coverage_mean"] if r else np.nan)
                    low.append(r["coverage_min"] if r else np.nan)
                x = np.arange(len(values))
                line, = ax.plot(x, mean, "o-", ms=3, lw=1, label=f"{k} mean")
                ax.plot(x, low, "s--", ms=3, lw=1, color=line.get_color(), alpha=0.6, label=f"{k} min")
            ax.set_xticks(np.arange(len(values)), [str(v) for v in values], fontsize=7)
            ax.tick_params(axis="y", labelsize=7)
            ax.set_title(f"{g}: {name}", fontsize=8)
            ax.axhline(0.9, color="gray", lw=0.5)
            ax.axhline(0.8, color="gray", lw=0.5, ls=":")
            ax.set_ylim(0, 1.02)
        axes[gi][0].set_ylabel("coverage", fontsize=8)
    axes[0][-1].legend(fontsize=6, loc="lower left")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    print(f"wrote {path}")
    return True


if __name__ == "__main__":
    main()
