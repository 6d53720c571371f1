"""`tdatrack bench` and the long-stream measurement (tiny networks, few frames)."""

import json

import pytest

from tdatrack.cli import main
from tdatrack.evaluation.speed import FrameRecipe, TrackerRecipe, measure, stream


def test_measure_reports_stages_fps_and_memory():
    r = measure(TrackerRecipe("torch", random="tiny", threads=1), FrameRecipe(frames=6, size=(160, 120)), warmup=1)
    assert r["frames"] == 5 and r["fps"] > 0
    assert set(r["stages"]) == {"crop", "network", "post"}
    assert r["stages"]["network"]["p95_ms"] >= r["stages"]["network"]["median_ms"] > 0
    assert r["peak_rss_mb"] >= r["rss_before_mb"] > 0
    peer = measure(TrackerRecipe("kcf"), FrameRecipe(frames=4, size=(160, 120)), warmup=1)
    assert peer["fps"] > 0 and peer["stages"] == {}


def test_stream_reports_first_and_last_windows():
    r = stream(TrackerRecipe("torch", random="tiny", threads=1), 30, FrameRecipe(frames=8, size=(160, 120)),
               window=10, log=lambda *_: None)
    assert [w["frames"] for w in r["windows"]] == [10, 20, 30]
    assert r["first_mean_ms"] > 0 and r["last_mean_ms"] > 0 and r["rss_last_mb"] > 0


def test_bench_cli_json(capsys):
    assert main(["bench", "--random", "tiny", "--backends", "torch", "--peers", "kcf", "--frames", "3",
                 "--size", "160x120", "--warmup", "1", "--threads", "1", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["cpu"] and [r["backend"] for r in doc["results"]] == ["torch", "kcf"]
    assert doc["results"][0]["stages"]["network"]["median_ms"] > 0


@pytest.mark.parametrize("argv", [
    ["bench", "--peers", "none"],
    ["bench", "--random", "tiny", "--backends", "onnx"],
    ["bench", "--random", "tiny", "--backends", "gpu"],
    ["bench", "--random", "tiny", "--peers", "dlib"],
    ["bench", "--random", "tiny", "--size", "12x9"],
    ["bench", "--random", "tiny", "--stream", "10"],
])
def test_bench_bad_input(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "\n" not in err
