"""Figure blocks of the NanoTrack v2 family (benchmarks/nano_scores.py, benchmarks/nano_speed.py;
see figures.py)."""

from __future__ import annotations

from figures import renderer, table

SET_NAMES = {
    "synth-night": "synth night",
    "nightsim": "second generator, night",
    "nightsim-dicm": "second generator over real low-light photos",
    "dark-real": "real clips made dark",
    "day-real": "real clips by day",
    "synth-day": "synth by day",
    "synth-dark": "synth by day made dark",
}


def _scores(doc) -> str:
    f = doc["figures"]
    sets = f["sets"]
    names = list(sets)
    head = ["success (OPE, tda protocol)"] + [f"{SET_NAMES.get(k, k)} ({sets[k]['sequences']})" for k in names]
    if "night_mean" in f:
        head.append("night mean")
    rows = []
    for t in f["trackers"]:
        row = [t] + [f"{sets[k]['trackers'][t]['success']:.3f}" for k in names]
        if "night_mean" in f:
            row.append(f"{f['night_mean'][t]:.3f}")
        rows.append(row)
    out = [table(head, rows)]
    models = list(f["models"])
    if "night_mean" in f and len(models) > 1:
        base = models[0]
        rel = [f"{m} {100 * (f['night_mean'][m] / f['night_mean'][base] - 1):+.1f} %" for m in models[1:]]
        out.append(f"\nNight mean relative to {base}: " + ", ".join(rel) + ".")
        if "tda-nano" in f["night_mean"] and "baseline-nano" in f["night_mean"]:
            r = f["night_mean"]["tda-nano"] / f["night_mean"]["baseline-nano"] - 1
            out.append(f"tda-nano relative to its day baseline at night: {100 * r:+.1f} %.")
    pairs = []
    for k in names:
        for key, p in sets[k].get("paired", {}).items():
            if key.startswith("tda-nano vs"):
                pairs.append(f"{SET_NAMES.get(k, k)}: {key} {p['change']:+.3f} "
                             f"({p['low']:+.3f} … {p['high']:+.3f}; {p['better']} better, "
                             f"{p['worse']} worse by more than 0.02)")
    if pairs:
        out.append("\nScene by scene (the mean change of success per sequence, its 95 % bootstrap interval):\n")
        out += [f"* {p}" for p in pairs]
    return "\n".join(out)


renderer("nano-scores-test", "nano_scores_test")(_scores)
renderer("nano-scores-val", "nano_scores_val")(_scores)


@renderer("nano-speed", "nano_speed")
def _speed(doc):
    f = doc["figures"]
    first = next(iter(f["models"]))
    rows = [[k, f"{r['median_ms']:.2f} ms", f"{r['p90_ms']:.2f} ms", f"{r['fps']:.0f}",
             f"{r['relative_to_' + first]:.2f}"] for k, r in f["trackers"].items()]
    w, h = f["frame_size"]
    return (table(["tracker", "median track call", "90th percentile", "FPS (median)", f"time relative to {first}"],
                  rows)
            + f"\n\n{f['threads']} threads, {f['clip']} at {w}x{h}, {f['rounds']} interleaved rounds of "
              f"{f['frames'] - 1} frames.")


@renderer("nano-seeds", "nano_seeds")
def _seeds(doc):
    f = doc["figures"]
    sets = list(f["sets"])
    head = ["run (recipe, seed)"] + [f"{SET_NAMES.get(k, k)} ({f['sets'][k]['sequences']})" for k in sets] + ["night mean"]
    rows = [[k] + [f"{f['sets'][s]['success'][k]:.3f}" for s in sets] + [f"{r['night_mean']:.3f}"]
            for k, r in f["runs"].items()]
    out = [table(head, rows), ""]
    for name, r in f["recipes"].items():
        over = ", ".join(r["overrides"]) or "as it is"
        out.append(f"* {name} (`{r['preset']}`, {over}): night mean {r['night_mean']:.3f} ± {r['night_std']:.3f} "
                   f"(standard deviation over seeds {', '.join(map(str, r['seeds']))}; "
                   f"{r['night_range'][0]:.3f}–{r['night_range'][1]:.3f}), by day {r['day_mean']:.3f}")
    for key, p in f["pairs"].items():
        ci = f", 95 % Welch interval {p['low']:+.3f} … {p['high']:+.3f}" if p["low"] is not None else ""
        out.append(f"* {key}: {p['difference']:+.3f} at night ({100 * p['relative']:+.1f} %{ci})")
    return "\n".join(out)
