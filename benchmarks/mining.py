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
with. Metrics: MOTA and IDF1 (motmetrics, IoU ≥ 0.5), ID switches, and the acceptance number:
for every GT object visible in ≥ 20 frames, the best single trajectory's coverage — the
fraction of the object's visible frames it covers at IoU ≥ 0.5.

    pip install motmetrics                 # the benchmark's only extra dependency
    python benchmarks/mining.py            # prints the table, writes benchmarks/mining.md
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
from tdatrack.mining.simulated import simulate_detections  # noqa: E402
from tdatrack.mining.trajectories import PostConfig, postprocess, raw_to_trajectories  # noqa: E402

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


# ----------------------------------------------------------------------------- simulated detector


def simulate(meta: dict, rng: np.random.Generator) -> list[Detections]:
    return simulate_detections(meta["gt"], tuple(meta["size"]), rng, lamp=np.asarray(meta["lamp"], float))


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


def methods():
    ours = AssociationConfig()
    shipped = PostConfig.legacy(max_gap=20, extrapolate=0)
    return {
        "per-frame detections (no association)": None,
        "official recipe (IoU ByteTrack, Kalman unused)": (AssociationConfig.official(), PostConfig.none(), False),
        "ours without post-processing": (ours, PostConfig.none(), True),
        "ours without LK points / camera motion (--association fast)": (
            AssociationConfig(use_points=False, camera_motion=False), PostConfig(), False),
        "the shipped models' mining (--association full-lk --legacy-post --max-gap 20 --extrapolate 0)":
            (AssociationConfig.full_lk(), shipped, True),
        "ours, full LK pass (--association full-lk)": (AssociationConfig.full_lk(), PostConfig(), True),
        "ours, sparse chains split (PostConfig(split_sparse=True))": (ours, PostConfig(split_sparse=True), True),
        "ours": (ours, PostConfig(), True),
    }


def run_method(spec, dets, meta, frames_cache):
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
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sequences", type=int, default=120)
    p.add_argument("--frames", type=int, default=150)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--cache", default=os.environ.get("TDATRACK_MINING_CACHE", "/tmp/tdatrack-mining-bench"))
    p.add_argument("--out", default=str(HERE / "mining.md"))
    p.add_argument("--no-yolox", action="store_true")
    args = p.parse_args(argv)
    size = (640, 360)
    cache = Path(args.cache)
    t0 = time.time()
    metas = [render_cached(cache, i, args.seed, args.frames, size) for i in range(args.sequences)]
    print(f"scenes ready in {time.time() - t0:.0f} s: " + ", ".join(
        f"{m['folder'].name} {m['kind']} ({int(np.isfinite(m['gt'][..., 0]).any(0).sum())} objects)" for m in metas))

    detectors = {"simulated": lambda m, i: (simulate(m, np.random.default_rng([args.seed, i, 11])), None)}
    shared = Path(os.environ.get("TDATRACK_SHARED", HERE.parent.parent / "shared"))
    onnx = shared / "models" / "yolox-nano" / "yolox_nano.onnx"
    if onnx.is_file() and not args.no_yolox:
        from tdatrack.mining.detectors import YoloxDetector
        from tdatrack.mining.prompts import parse_prompt

        yx = {}

        def run_yolox(m, i):
            kind = m["kind"]
            if kind not in yx:
                yx[kind] = YoloxDetector(parse_prompt(PROMPTS[kind]), weights=onnx, score_threshold=0.02)
            return yolox_detections(m, yx[kind])

        detectors["yolox (offline)"] = run_yolox

    rows, speeds, det_fps, recall, per_target = [], {}, {}, {}, {}
    for dname, make in detectors.items():
        results = {name: [] for name in methods()}
        hit = total = 0
        for i, m in enumerate(metas):
            dets, fps = make(m, i)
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
                trajs, sp = run_method(spec, dets, m, frames_cache)
                r = evaluate(m["gt"], trajs)
                results[name].append(r)
                if sp:
                    speeds.setdefault(name, []).append(sp)
        recall[dname] = hit / max(total, 1)
        per_target[dname] = [r["target_coverage"] for r in results["ours"]]
        for name, rs in results.items():
            cov = np.concatenate([r["coverage"] for r in rs])
            rows.append((dname, name, np.mean([r["mota"] for r in rs]), np.mean([r["idf1"] for r in rs]),
                         sum(r["idsw"] for r in rs), float(np.mean(cov)), float(np.mean(cov >= 0.9)),
                         float(np.mean([r["target_coverage"] for r in rs])), sum(r["trajectories"] for r in rs)))
    n_obj = sum(int((np.isfinite(m["gt"][..., 0]).sum(0) >= 20).sum()) for m in metas)
    header = ("| detector | association | MOTA | IDF1 | ID sw. | best-trajectory coverage (mean) | "
              "objects covered ≥ 90 % | target coverage | trajectories |")
    lines = [header, "|" + "---|" * 9]
    for d, name, mota, idf1, idsw, cov, c90, tcov, ntr in rows:
        lines.append(f"| {d} | {name} | {mota:.3f} | {idf1:.3f} | {idsw} | {cov:.1%} | {c90:.0%} | {tcov:.1%} | {ntr} |")
    table = "\n".join(lines)
    print(table)
    kinds = ", ".join(f"{m['folder'].name}: {m['kind']}" for m in metas)
    speed = ", ".join(f"{k}: {np.mean(v):.0f} frames/s" for k, v in speeds.items())
    dfps = ", ".join(f"{k}: {np.mean(v):.1f} frames/s" for k, v in det_fps.items())
    rec = ", ".join(f"{k} {v:.0%}" for k, v in recall.items())
    # 95 % bootstrap interval of the mean over scenes: one scene's target lost or kept moves a
    # 40-scene mean by 1-2 points, so the headline is read with its spread
    intervals = {k: bootstrap_interval(vs) for k, vs in per_target.items()}
    targets = "; ".join(f"{k}: " + ", ".join(f"{v:.1%}" for v in vs) + f" (mean {np.mean(vs):.1%}, 95 % bootstrap "
                        f"interval {intervals[k][0]:.1%}–{intervals[k][1]:.1%}; lowest {min(vs):.1%}; "
                        f"{sum(v >= 0.9 for v in vs)} of {len(vs)} scenes at ≥ 90 %, median {np.median(vs):.1%})"
                        for k, vs in per_target.items())
    md = f"""# Mining: trajectory quality on synthetic night videos

Generated by `python benchmarks/mining.py` (seed {args.seed}, {args.sequences} night scenes of
{args.frames} frames at {size[0]}x{size[1]}; {kinds}). GT: every object of the scene's kind
({n_obj} objects visible in ≥ 20 frames), boxes computed from the scene's agents (see the script's
docstring). MOTA/IDF1 from motmetrics at IoU ≥ 0.5, averaged over sequences; ID switches summed.
*Coverage*: for each GT object, the fraction of its visible frames covered at IoU ≥ 0.5 by its best
single trajectory (what one training track gets out of it); *target*: the scene's tracked target.

{table}

Target coverage of *ours* per scene (seq001 …): {targets}. Interpolated gaps and extrapolated
ends that pass through an occlusion count as false positives in MOTA (the GT hides an occluded
object): that is what the longer gaps trade for coverage.

Simulated detector: GT through a night failure model (missed frames in runs ≈ 25 %, jitter 6 % of
the size on the centre and 8 % on the size, scores N(0.55, 0.2) lowered for small objects, 5 %
partial boxes, 5 % duplicates, Poisson(1.5) clutter boxes a frame, a persistent lamp). YOLOX:
YOLOX-Nano (ONNX, CPU) with the prompt "{PROMPTS['car']}"/"{PROMPTS['person']}"/"{PROMPTS['bike']}"
for car/person/bike scenes, score threshold 0.02; synthetic top-down night sprites are far from its
COCO training data, so its numbers say more about the detector than about the association.
Detector recall (a detection at IoU ≥ 0.5 with a visible GT box, any score): {rec}.

Association speed in this run ({_machine()}; ours runs LK on 160-px copies of the frames,
full-lk on the 640x360 frames): {speed}.
Detector speed: {dfps or 'n/a'}.
"""
    Path(args.out).write_text(md)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
