"""Paired comparison of trackers: known answers, determinism, the `tdatrack eval --baseline` path."""

import json

import numpy as np
import pytest

from tdatrack.cli import main
from tdatrack.errors import TdaError
from tdatrack.evaluation.compare import format_comparisons, paired_comparison

from test_eval_cli import case  # noqa: F401  (the golden benchmark folder as a fixture)


def test_a_constant_change_has_a_point_interval():
    base = {f"s{i}": 0.1 * i for i in range(8)}
    up = {k: v + 0.05 for k, v in base.items()}
    c = paired_comparison(up, base, tracker="up", baseline="base")
    assert c.sequences == 8 and c.better == 8 and c.worse == 0
    assert c.mean_change == pytest.approx(0.05)
    assert c.low == pytest.approx(0.05) and c.high == pytest.approx(0.05)
    assert c.value - c.baseline_value == pytest.approx(0.05)


def test_counts_margin_common_sequences_and_nan():
    a = {"a": 0.50, "b": 0.50, "c": 0.50, "d": 0.50, "e": float("nan"), "only_a": 1.0}
    b = {"a": 0.40, "b": 0.49, "c": 0.60, "d": 0.53, "e": 0.2, "only_b": 0.0}
    c = paired_comparison(a, b, margin=0.02)
    assert c.sequences == 4  # a-d: only_a / only_b are not common, e is NaN on one side
    assert (c.better, c.worse) == (1, 2)  # +0.10 / +0.01 (within) / -0.10 / -0.03
    assert c.mean_change == pytest.approx((0.10 + 0.01 - 0.10 - 0.03) / 4)
    assert c.low <= c.mean_change <= c.high
    assert (paired_comparison(a, b, margin=0.05).better, paired_comparison(a, b, margin=0.05).worse) == (1, 1)


def test_interval_is_seeded_and_matches_a_direct_bootstrap():
    rng = np.random.default_rng(3)
    a = {f"s{i}": float(v) for i, v in enumerate(rng.uniform(0, 1, 30))}
    b = {f"s{i}": float(v) for i, v in enumerate(rng.uniform(0, 1, 30))}
    c1 = paired_comparison(a, b, seed=7, resamples=4000)
    c2 = paired_comparison(a, b, seed=7, resamples=4000)
    assert c1 == c2
    d = np.array([a[k] - b[k] for k in a])
    means = np.sort(d[np.random.default_rng(0).integers(0, 30, (20000, 30))].mean(axis=1))
    # the normal approximation of the mean's spread, to the bootstrap's own noise
    se = d.std(ddof=0) / np.sqrt(30)
    assert c1.high - c1.low == pytest.approx(2 * 1.96 * se, rel=0.08)
    assert c1.low == pytest.approx(np.percentile(means, 2.5), abs=0.01)
    assert paired_comparison(a, b, seed=8, resamples=4000) != c1  # another seed, another draw


def test_bad_inputs():
    with pytest.raises(TdaError, match="no scored sequence in common"):
        paired_comparison({"a": 1.0}, {"b": 1.0}, tracker="x", baseline="y")
    with pytest.raises(TdaError, match="level"):
        paired_comparison({"a": 1.0}, {"a": 1.0}, level=1.5)
    with pytest.raises(TdaError, match="margin"):
        paired_comparison({"a": 1.0}, {"a": 1.0}, margin=-1)


def test_table_format():
    c = paired_comparison({"a": 0.6, "b": 0.4}, {"a": 0.5, "b": 0.5}, tracker="mine", baseline="CSRT")
    text = format_comparisons([c])
    assert "paired against CSRT" in text and "mine" in text and "+0.000" in text
    assert format_comparisons([]) == ""


def test_eval_baseline_cli(case, capsys, tmp_path):  # noqa: F811
    bench, res = case
    out = tmp_path / "cmp.json"
    # the baseline is loaded even when --trackers leaves it out
    assert main(["eval", "--root", str(bench), "--results", str(res), "--trackers", "noisy", "perfect",
                 "--baseline", "lost", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "paired against lost" in text
    doc = json.loads(out.read_text())
    cmp = doc["comparison"]
    assert cmp["baseline"] == "lost" and set(cmp["trackers"]) == {"noisy", "perfect"}
    per = doc["trackers"]
    for t in ("noisy", "perfect"):
        for m in ("success", "precision", "norm_precision"):
            c = cmp["trackers"][t][m]
            want = [per[t]["per_sequence"][s][m] - per["lost"]["per_sequence"][s][m]
                    for s in per[t]["per_sequence"]]
            assert c["mean_change"] == pytest.approx(float(np.mean(want)))
            assert c["better"] == sum(w > 0.02 for w in want) and c["worse"] == sum(w < -0.02 for w in want)
    assert cmp["trackers"]["perfect"]["success"]["better"] >= 1


def test_eval_baseline_errors(case, capsys):  # noqa: F811
    bench, res = case
    assert main(["eval", "--root", str(bench), "--results", str(res), "--baseline", "nope"]) == 2
    err = capsys.readouterr().err
    assert "nope" in err and len(err.strip().splitlines()) == 1
    assert main(["eval", "--root", str(bench), "--results", str(res), "--baseline", "lost", "--margin", "-1"]) == 2
    assert "--margin" in capsys.readouterr().err
