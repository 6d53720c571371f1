"""The figure blocks of benchmarks/mining.md and docs/mining.md.

Drawn from ``benchmarks/results/mining.json`` (``python benchmarks/mining.py``: trajectory quality
on synthetic night scenes) and ``benchmarks/results/mining_speed.json``
(``python benchmarks/mining_speed.py``: association and detector frames/s). Loaded by
``benchmarks/figures.py``, which rewrites the blocks:

    python benchmarks/figures.py
"""

from __future__ import annotations

from figures import renderer, table

# the rows of the main table of benchmarks/mining.md, in its order; the rest are one-change ablations
MAIN = ["per-frame", "official", "ours-no-post", "fast", "shipped", "full-lk", "split-sparse", "ours"]
# what docs/mining.md compares ours with, each a single change
ABLATIONS = ["fast", "points-only", "camera-only", "camera-fb", "full-lk", "lk-levels-1", "lk-window-7",
             "linear-resize", "grid-2", "camera-grid-6x4", "image-coords", "narrow-gate", "split-sparse",
             "high-thresh-0.40", "shipped", "official"]


def _pct(v: float, digits: int = 1) -> str:
    return f"{v:.{digits}%}"


def _points(v: float) -> str:
    """A difference of two fractions, in percentage points."""
    return f"{round(v * 100, 1) + 0.0:+.1f}"  # + 0.0: no "-0.0"


def _load(doc: dict) -> str:
    load = doc.get("host", {}).get("load_average")
    cores = doc.get("host", {}).get("cpu", {}).get("cores", "?")
    if not load:
        return "load average not recorded"
    return f"load average {' / '.join(f'{x:.2f}' for x in load)} (1 / 5 / 15 min) on {cores} cores"


def _rows(doc: dict, detector: str | None = None) -> dict[tuple[str, str], dict]:
    return {(r["detector"], r["method"]): r for r in doc["figures"]["rows"]
            if detector is None or r["detector"] == detector}


# --- benchmarks/results/mining.json -----------------------------------------------------------------

@renderer("mining-settings", "mining")
def _settings(doc):
    f = doc["figures"]
    s = f["settings"]
    kinds = ", ".join(f"{k}: {v}" for k, v in f["kinds"].items())
    per = ", ".join(f"{d}: {n}" for d, n in s["scenes_per_detector"].items())
    return (f"Seed {s['seed']}, {s['sequences']} night scenes of {s['frames']} frames at "
            f"{s['size'][0]}x{s['size'][1]} ({kinds}); {s['objects']} GT objects visible in at least 20 frames. "
            f"Scenes run per detector: {per}. OpenCV {s['opencv']}. Run time: scenes rendered or loaded in "
            f"{f['seconds']['scenes']} s, detection, association and evaluation {f['seconds']['evaluation']} s "
            f"({_load(doc)}).")


def _quality_row(r: dict) -> list:
    return [r["detector"], r["label"], f"{r['mota']:.3f}", f"{r['idf1']:.3f}", r["id_switches"],
            _pct(r["coverage"]), _pct(r["covered_90"], 0), _pct(r["target_coverage"]), r["trajectories"]]


QUALITY_HEADER = ["detector", "association", "MOTA", "IDF1", "ID sw.", "best-trajectory coverage (mean)",
                  "objects covered ≥ 90 %", "target coverage", "trajectories"]


@renderer("mining-table", "mining")
def _table(doc):
    rows = [r for r in doc["figures"]["rows"] if r["method"] in MAIN]
    rows.sort(key=lambda r: (r["detector"] != "simulated", MAIN.index(r["method"])))
    return table(QUALITY_HEADER, [_quality_row(r) for r in rows])


@renderer("mining-ablations", "mining")
def _ablations(doc):
    """Ours against single changes, simulated detector, with the differences to ours."""
    rows = _rows(doc, "simulated")
    ours = rows[("simulated", "ours")]
    out = [["**ours** (`--association tdatrack`, default post-processing)", _pct(ours["target_coverage"]), "",
            _pct(ours["coverage"]), "", f"{ours['mota']:.3f}", "", f"{ours['idf1']:.3f}", ours["id_switches"]]]
    for key in ABLATIONS:
        r = rows.get(("simulated", key))
        if r is None:
            continue
        out.append([r["label"], _pct(r["target_coverage"]), _points(r["target_coverage"] - ours["target_coverage"]),
                    _pct(r["coverage"]), _points(r["coverage"] - ours["coverage"]), f"{r['mota']:.3f}",
                    _points(r["mota"] - ours["mota"]), f"{r['idf1']:.3f}", r["id_switches"]])
    n = ours["scenes"]
    return (table(["association (simulated detector)", "target coverage", "Δ points", "all objects (mean)",
                   "Δ points", "MOTA", "Δ points", "IDF1", "ID sw."], out)
            + f"\n\n{n} scenes of `benchmarks/mining.py`; Δ: the difference to ours in percentage points "
              f"(MOTA ×100).")


@renderer("mining-targets", "mining")
def _targets(doc):
    lines = []
    for det, t in doc["figures"]["target"].items():
        lo, hi = t["interval_95"]
        per = ", ".join(_pct(v) for v in t["per_scene"])
        lines.append(f"* {det}: mean {_pct(t['mean'])}, 95 % bootstrap interval {_pct(lo)}–{_pct(hi)}, lowest "
                     f"{_pct(t['lowest'])}, {t['at_90']} of {t['scenes']} scenes at ≥ 90 %, median "
                     f"{_pct(t['median'])}. Per scene (seq001 …): {per}.")
    return "\n".join(lines)


@renderer("mining-target-summary", "mining")
def _target_summary(doc):
    """One line: the default's target coverage with its interval (docs/mining.md)."""
    f = doc["figures"]
    t = f["target"]["simulated"]
    rows = _rows(doc, "simulated")
    lo, hi = t["interval_95"]
    ours, full, shipped = rows[("simulated", "ours")], rows[("simulated", "full-lk")], rows[("simulated", "shipped")]
    return (f"Target coverage of ours over the {t['scenes']} scenes: mean {_pct(t['mean'])} (95 % bootstrap "
            f"interval {_pct(lo)}–{_pct(hi)}; {t['at_90']} of {t['scenes']} scenes at ≥ 90 %, median "
            f"{_pct(t['median'])}, lowest {_pct(t['lowest'])}); all objects {_pct(ours['coverage'])}, MOTA "
            f"{ours['mota']:.3f}, IDF1 {ours['idf1']:.3f}, {ours['id_switches']} ID switches. Full LK pass: "
            f"target coverage {_pct(full['target_coverage'])}; the shipped models' mining "
            f"{_pct(shipped['target_coverage'])}.")


@renderer("mining-run-speed", "mining")
def _run_speed(doc):
    f = doc["figures"]
    labels = f["methods"]
    recall = ", ".join(f"{d} {_pct(v, 0)}" for d, v in f["recall"].items())
    det = ", ".join(f"{d} {v:.1f} frames/s" for d, v in f["detector_fps"].items()) or "n/a"
    rows = [[labels.get(k, k), f"{v:,.0f}"] for k, v in f["association_fps"].items()]
    return (f"Detector recall (a detection at IoU ≥ 0.5 with a visible GT box, any score): {recall}. "
            f"Detector speed: {det}.\n\n"
            + table(["association (mean over scenes of this run)", "frames/s"], rows)
            + f"\n\nMeasured beside the evaluation, {_load(doc)}: a rough guide only; "
              f"`benchmarks/mining_speed.py` times them properly.")


# --- benchmarks/results/mining_speed.json -----------------------------------------------------------

@renderer("mining-speed", "mining_speed")
def _speed(doc):
    f = doc["figures"]
    s = f["settings"]
    rows = [[a["label"], f"{a['fps']:,.0f}", f"{a['fps_rounds'][0]:,.0f}–{a['fps_rounds'][-1]:,.0f}",
             f"{a['post_ms']:.0f} ms"] for a in f["association"]]
    stages = ", ".join(f"{k} {v:.0f} µs" for k, v in f["stages_us"].items())
    dets = []
    for d in f["detectors"]:
        if d["runtime"] == "onnxruntime":
            dets.append([f"{d['detector']} (onnxruntime), tiles {d['tiles']}", f"{d['fps']:.1f}"])
        else:
            name = f"{d['detector']} (random weights, {d['params_m']:.0f} M params, torch CPU {d['threads']} threads)"
            dets.append([name, f"{d['fps']:.2f}"])
    text = (f"Association: {s['objects']} objects, {s['frames']} frames of {s['size'][0]}x{s['size'][1]} "
            f"({s['detections_per_frame']:.1f} detections a frame), OpenCV {s['opencv']}, median of "
            f"{s['rounds']} interleaved rounds; {_load(doc)}.\n\n"
            + table(["association", "frames/s", "rounds", "post-processing (whole video)"], rows)
            + f"\n\nWhere a frame's time goes (ours): {stages}.")
    if dets:
        text += (f"\n\nDetectors on one 1920x1080 night frame ({s['detector_frame']}), CPU:\n\n"
                 + table(["detector", "frames/s"], dets))
    return text


@renderer("mining-speed-summary", "mining_speed")
def _speed_summary(doc):
    """The association speeds docs/mining.md quotes, as ratios measured in the same run."""
    f = doc["figures"]
    a = {r["method"]: r for r in f["association"]}
    st = f["stages_us"]
    total = sum(st.values())
    ours, full = a["ours"]["fps"], a["full-lk"]["fps"]
    return (f"{f['settings']['objects']} objects, {f['settings']['frames']} frames, one run ({_load(doc)}): ours "
            f"{ours:,.0f} frames/s, `--association full-lk` {full:,.0f} (ours runs ×{ours / full:.1f} as fast), "
            f"`--association fast` {a['fast']['fps']:,.0f}, the official recipe {a['official']['fps']:,.0f}; "
            f"ours with `camera_fb_check=True` {a['camera-fb']['fps']:,.0f} (ours runs ×{ours / a['camera-fb']['fps']:.2f} as fast). "
            f"A frame of ours: " + ", ".join(f"{k} {v / 1000:.2f} ms" for k, v in st.items())
            + f" (total {total / 1000:.2f} ms).")


# --- benchmarks/results/mining_sweep*.json (python benchmarks/mining.py --sweep) -------------------

def _setting(p: dict) -> str:
    return f"{p['miss']:.0%} missed, {p['scores']} scores, {p['fp']:g} FP a frame, {p['jitter']:.0%} jitter"


def _sweep_summary(doc, split: str) -> str:
    """Per generator and method: the grid point, and the acceptance box's lowest mean and lowest object."""
    f = doc["figures"]
    s = f["settings"]
    gp = s["grid_point"]
    out = []
    for g, by_method in f["acceptance"].items():
        for k, a in by_method.items():
            r = next(r for r in f["rows"] if r["generator"] == g and r["method"] == k and r["setting"] == gp)
            out.append([g, f["methods"].get(k, k), f"{r['coverage_mean']:.3f} / {r['coverage_min']:.3f}",
                        a["points"], f"{a['lowest_mean']:.3f} ({_setting(a['lowest_mean_at'])})",
                        f"{a['lowest_object']:.3f} ({_setting(a['lowest_object_at'])})", a["objects_below_80"],
                        "**yes**" if a["passes"] else "no"])
    objs = ", ".join(f"{g} {n}" for g, n in f["objects"].items())
    scenes = (f"scene {s['start'] + 1}" if s["sequences"] == 1
              else f"scenes {s['start'] + 1}–{s['start'] + s['sequences']}")
    return (f"{split}: {scenes} of each generator, {s['frames']} "
            f"frames at {s['size'][0]}x{s['size'][1]}, objects visible in at least 20 frames: {objs}.\n\n"
            + table(["generator", "association", f"at the grid point ({_setting(gp)}): mean / lowest object",
                     "box points", "lowest mean over the box", "lowest object over the box",
                     "(object, box point) pairs < 0.80",
                     "mean ≥ 0.90 and every object ≥ 0.80"], out))


@renderer("mining-sweep-summary", "mining_sweep")
def _sweep_heldout(doc):
    return _sweep_summary(doc, "Held-out")


@renderer("mining-sweep-validation", "mining_sweep_validation")
def _sweep_validation(doc):
    return _sweep_summary(doc, "Validation")


@renderer("mining-sweep-table", "mining_sweep")
def _sweep_table(doc):
    """Every setting of the held-out sweep: mean / lowest object coverage (objects under 0.80)."""
    f = doc["figures"]
    keys = list(dict.fromkeys(r["method"] for r in f["rows"]))
    gens = f["settings"]["generators"]
    points = list({json_key(r["setting"]): r["setting"] for r in f["rows"]}.values())
    rows = []
    for g in gens:
        for p in points:
            cells = []
            for k in keys:
                r = next(r for r in f["rows"] if r["generator"] == g and r["setting"] == p and r["method"] == k)
                cells.append(f"{r['coverage_mean']:.3f} / {r['coverage_min']:.3f} ({r['below_80']})")
            box = next(r["in_box"] for r in f["rows"] if r["setting"] == p)
            rows.append([g, f"{p['miss']:.0%}", p["scores"], f"{p['fp']:g}", f"{p['jitter']:.0%}",
                         "✓" if box else "", *cells])
    text = table(["generator", "missed", "scores", "FP a frame", "jitter", "in the box",
                  *[f"{f['methods'].get(k, k)}: mean / lowest (< 0.80)" for k in keys]], rows)
    if f.get("plot"):
        text += f"\n\n![coverage along each axis, the others at the grid point]({_rel_img(f['plot'])})"
    return text


def json_key(p: dict) -> str:
    return f"{p['miss']}|{p['scores']}|{p['fp']}|{p['jitter']}"


def _rel_img(path: str) -> str:
    """docs/img/x.png as the documents under docs/ and benchmarks/ link it."""
    return "../" + path


# --- benchmarks/results/mining_real.json (python benchmarks/mining_real.py) ------------------------

@renderer("mining-real", "mining_real")
def _real(doc):
    f = doc["figures"]
    s = f["settings"]
    rows, sheets = [], []
    for name, v in f["videos"].items():
        if "error" in v:
            rows.append([name, "", "", f"failed: {v['error']}", "", "", "", ""])
            continue
        if "stills" in v:
            continue
        b = v["best"][0] if v["best"] else None
        src = v["frames_by_source"] or {}
        rows.append([f"{name} (`{v['source']}`, prompt `{v['prompt']}`)", v["frames"], v["trajectories"],
                     f"{v['frames_covered']} covered by a trajectory, {v['frames_with_a_detected_box']} with a "
                     f"detected box",
                     ", ".join(f"{k} {n}" for k, n in src.items()),
                     (f"{b['frames']} frames ({b['first'] + 1}–{b['last'] + 1}): {b['detected']} detected, "
                      f"{b['tracked']} tracked, {b['interpolated']} interpolated, {b['extrapolated']} extrapolated"
                      if b else "none"),
                     (f"{v['gapfill']['fps_per_object']:,.1f} ({v['gapfill']['tracked']} of "
                      f"{v['gapfill']['frames']} gap frames tracked)" if (v.get("gapfill") or {}).get("fps_per_object")
                      else "–"),
                     f"{v['wall_seconds']:.0f} s"])
        if v.get("sheet"):
            sheets.append(f"`{v['sheet']}`")
    text = (f"YOLOX-Nano (onnxruntime, CPU), whole frame + {s['tiles']}x{s['tiles']} tiles, score floor "
            f"`{s['box_threshold']}`; `--association offline`, gap filling `{s['gapfill']}`; {s['machine']}.\n\n"
            + table(["video", "frames", "trajectories", "frames covered", "trajectory frames by provenance",
                     "the trajectory with the most trusted frames", "gap filling, frames/s per object",
                     "wall time (shared machine)"], rows))
    st = f["videos"].get("darktrack2021-first-frames")
    if st and "stills" in st:
        text += (f"\n\nDarkTrack2021 first frames (stills: detections only, the paper's preset prompt): "
                 f"{st['stills']} stills, {st['with_a_detection_at_0.3']} with a detection scoring at least "
                 f"`0.3`, {len(st['failed'])} failed; {st['detector_fps']} stills/s.")
        sheets.append(f"`{st['sheet']}`")
    if sheets:  # the shared footage is for testing, not redistribution: the sheets stay local
        text += ("\n\nContact sheets (written by the script into its `--img` folder, not committed, as the "
                 "footage may not be redistributed): " + ", ".join(sheets) + ".")
    return text


@renderer("mining-person11", "mining_real")
def _person11(doc):
    v = doc["figures"]["videos"].get("person11", {})
    if "best" not in v or not v["best"]:
        return "person11: " + v.get("error", "no trajectory")
    b = v["best"][0]
    runs = ", ".join(f"{a}–{c}" for a, c in v.get("longest_missing_runs", [])) or "none"
    text = (f"Trajectory {b['id']}, the one with the most trusted frames: frames {b['first'] + 1}–{b['last'] + 1} "
            f"of {v['frames']} ({b['frames']} frames: {b['detected']} detected, {b['tracked']} tracked, "
            f"{b['interpolated']} interpolated, {b['extrapolated']} extrapolated; {b['trusted']} trusted, "
            f"confidence {b['confidence']}). Frames without a box of it: {runs}.")
    if v.get("frame_rows"):
        rows = [[f, "–" if box is None else ", ".join(f"{x:.1f}" for x in box), src] for f, box, src in v["frame_rows"]]
        text += ("\n\nIts box (x, y, w, h in the 1920x1080 frame) and where it came from, every "
                 f"{v['frame_rows'][1][0] - v['frame_rows'][0][0] if len(v['frame_rows']) > 1 else 1}th frame "
                 f"(the same frames as `{v.get('frame_by_frame', 'the sheet')}`, which the script writes):\n\n"
                 + table(["frame", "box", "provenance"], rows))
    return text


# --- benchmarks/results/mining_speed_offline.json (python benchmarks/mining_speed.py --offline) -----

@renderer("mining-speed-offline", "mining_speed_offline")
def _speed_offline(doc):
    f = doc["figures"]
    s = f["settings"]
    def cpu(v):
        return f"{v:,.0f}" if v else "–"

    rows = [[a["label"], f"{a['fps']:,.0f}", f"{a['fps_rounds'][0]:,.0f}–{a['fps_rounds'][-1]:,.0f}",
             cpu(a.get("fps_cpu"))] for a in f["association"]]
    gf = [[g["tracker"], g["frames"], f"{g['fps_per_object']:,.1f}", cpu(g.get("fps_per_object_cpu")),
           g["gap_frames"], g["tracked"]] for g in f["gapfill"]]
    return (f"Association: {s['objects']} objects, {s['frames']} frames of {s['size'][0]}x{s['size'][1]} "
            f"({s['detections_per_frame']:.1f} detections a frame), median of {s['rounds']} interleaved rounds, "
            f"OpenCV {s['opencv']}; {_load(doc)}.\n\n"
            + table(["association (tracklets, linking and trajectories)", "frames/s", "rounds",
                     "frames per CPU second"], rows)
            + "\n\nGap filling, frames per second per object (one object through one gap frame, forwards and "
              "backwards, the trackers' inits included):\n\n"
            + table(["tracker", "frames", "frames/s per object", "per CPU second", "gap frames",
                     "tracked (passes agreeing)"], gf))
