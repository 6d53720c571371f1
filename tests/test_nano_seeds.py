"""benchmarks/nano_seeds.py: its recipe rules and the Welch interval, against scipy's own test."""

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
import nano_seeds  # noqa: E402

from tdatrack.errors import TdaError  # noqa: E402


def test_recipes_parse_and_bad_ones_are_refused():
    assert nano_seeds.parse_recipe("tda01=tda-nano,da.adv_weight=0.1") == ("tda01", "tda-nano", ["da.adv_weight=0.1"])
    assert nano_seeds.parse_recipe("baseline=baseline-nano") == ("baseline", "baseline-nano", [])
    for bad in ("tda", "=tda-nano", "tda=", "tda=x=1", "tda-s2=tda-nano", "tda=tda-nano,seed=3",
                "tda=tda-nano,out=x", "tda=tda-nano,novalue", "a/b=tda-nano"):
        with pytest.raises(TdaError, match="--recipe"):
            nano_seeds.parse_recipe(bad)


def test_welch_interval_is_scipys():
    a, b = [0.524, 0.531, 0.509, 0.540], [0.517, 0.499, 0.522]
    w = nano_seeds.welch(a, b)
    ref = stats.ttest_ind(a, b, equal_var=False).confidence_interval(0.95)
    assert w["difference"] == pytest.approx(np.mean(a) - np.mean(b), abs=1e-15)
    assert w["relative"] == pytest.approx((np.mean(a) - np.mean(b)) / np.mean(b), rel=1e-12)
    # a few roundings of means and variances of numbers near 0.5: far below 1e-12
    assert (w["low"], w["high"]) == pytest.approx((ref.low, ref.high), abs=1e-12)
    one = nano_seeds.welch([0.5], [0.4, 0.45])
    assert one["low"] is None and one["difference"] == pytest.approx(0.075)


def test_the_command_line_refuses_bad_input_in_one_line(tmp_path, capsys):
    assert nano_seeds.main(["--work", str(tmp_path / "none"), "--recipe", "b=baseline-nano"]) == 2
    assert "--work" in capsys.readouterr().err
    for seeds in ("1,1", "one", ""):
        assert nano_seeds.main(["--work", str(tmp_path), "--recipe", "b=baseline-nano", "--seeds", seeds]) == 2
        assert "--seeds" in capsys.readouterr().err
    assert nano_seeds.main(["--work", str(tmp_path), "--recipe", "b=baseline-nano", "--recipe", "b=tda-nano"]) == 2
    assert "twice" in capsys.readouterr().err
