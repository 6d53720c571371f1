"""Time `tdatrack eval` on 40 sequences x 2000 frames x 10 trackers (800k boxes per metric).

Synthetic random GT (with NaN rows, zero rows and boxes on the image border) and
results are written to a temporary folder; then we time

* ours, in-process (``tdatrack.cli.main``: reading GT + result files, all three
  metrics, the table) and as a fresh ``python -m tdatrack eval`` process;
* the TDA-Track toolkit's real ``tools/eval.py --num 1`` (and, with ``--pysot``, the
  pysot-toolkit's OPEBenchmark, numba JIT included), when their sources are found
  under /work/scratch (``--toolkits DIR``), on the same files;

and print the ratio. Usage: python benchmarks/eval_speed.py [--toolkits DIR] [--pysot]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

N_SEQ, N_FRAMES, N_TRACKERS = 40, 2000, 10
REPEATS = 5
TOOLKIT_CANDIDATES = [Path("/work/scratch/toolkits"), Path("/work/scratch/official")]


def write_rows(path: Path, arr: np.ndarray) -> None:
    # "%.2f"-style text, NaN spelled "nan": what trackers and annotation tools write
    text = "\n".join(",".join(r) for r in np.char.mod("%.2f", arr).tolist()) + "\n"
    path.write_text(text.replace("nan", "NaN"))


def make_case(root: Path, seed: int = 0) -> tuple[Path, Path]:
    import cv2

    rng = np.random.default_rng(seed)
    bench, results = root / "NAT2021", root / "results" / "NAT2021"
    tiny = np.zeros((4, 4, 3), np.uint8)
    for s in range(N_SEQ):
        name = f"seq{s:02d}"
        xy = np.abs(np.cumsum(rng.normal(0, 3, (N_FRAMES, 2)), axis=0) + rng.uniform(50, 600, 2))
        wh = np.clip(np.cumsum(rng.normal(0, 0.5, (N_FRAMES, 2)), axis=0) + rng.uniform(20, 80, 2), 4, None)
        gt = np.hstack([xy, wh])
        gt[rng.random(N_FRAMES) < 0.02] = np.nan
        gt[rng.random(N_FRAMES) < 0.02] = 0
        gt[rng.random(N_FRAMES) < 0.03, 0] = 0  # on the left border
        (bench / "data_seq" / name).mkdir(parents=True)
        cv2.imwrite(str(bench / "data_seq" / name / "000001.jpg"), tiny)  # the toolkit reads frame 1
        (bench / "anno").mkdir(exist_ok=True)
        write_rows(bench / "anno" / f"{name}.txt", gt)
        for t in range(N_TRACKERS):
            pred = np.nan_to_num(gt, nan=100.0) + rng.normal(0, 2 + 3 * t, gt.shape)
            pred[:, 2:] = np.abs(pred[:, 2:]) + 1
            d = results / f"tracker{t}"
            d.mkdir(parents=True, exist_ok=True)
            write_rows(d / f"{name}.txt", pred)
    return bench, results


def time_ours(bench: Path, results: Path) -> tuple[float, float, dict]:
    from tdatrack.cli import main

    times = []
    for _ in range(REPEATS):  # this shared VM is noisy: report the median of a few runs
        out = io.StringIO()
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(out):
            code = main(["eval", "--root", str(bench), "--results", str(results),
                         "--json", str(bench.parent / "ours.json")])
        times.append(time.perf_counter() - t0)
        assert code == 0, out.getvalue()
    inproc = float(np.median(times))
    print(f"  in-process runs: {', '.join(f'{t:.3f}' for t in times)} s")
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "tdatrack", "eval", "--root", str(bench), "--results", str(results)],
                   check=True, capture_output=True)
    fresh = time.perf_counter() - t0
    return inproc, fresh, json.loads((bench.parent / "ours.json").read_text())


def find_tda(base: Path | None) -> Path | None:
    for c in ([base] if base else TOOLKIT_CANDIDATES):
        for d in (c / "TDA-Track" / "TDA-Track", c / "TDA-Track"):
            if (d / "toolkit" / "evaluation").is_dir() and (d / "tools" / "eval.py").is_file():
                return d
    return None


def time_tda(tda: Path, root: Path) -> tuple[float, str]:
    work = root / "tda"
    shutil.copytree(tda / "toolkit", work / "toolkit")
    (work / "tools").mkdir(parents=True)
    shutil.copy(tda / "tools" / "eval.py", work / "tools" / "eval.py")
    (work / "test_dataset").mkdir()
    os.symlink(root / "NAT2021", work / "test_dataset" / "NAT2021")  # its hard-coded GT path
    env = dict(os.environ, PYTHONPATH=str(work))
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "tools/eval.py", "-p", str(root / "results"), "-d", "NAT2021", "-n", "1"],
                       cwd=work, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if p.returncode:
        raise RuntimeError(p.stderr[-2000:])
    return wall, p.stdout


PYSOT_DRIVER = r"""
import sys, types, json, time
sys.modules['pysot.utils.region'] = types.ModuleType('pysot.utils.region')  # OPE never calls it
sys.path.insert(0, sys.argv[1])
from pysot.datasets import UAVDataset
from pysot.evaluation import OPEBenchmark
ds = UAVDataset('UAV123', sys.argv[2]); trackers = sorted(json.loads(sys.argv[4]))
ds.set_tracker(sys.argv[3], trackers); b = OPEBenchmark(ds)
s = {}; [s.update(b.eval_success(t)) for t in trackers]
p = {}; [p.update(b.eval_precision(t)) for t in trackers]
n = {}; [n.update(b.eval_norm_precision(t)) for t in trackers]
"""


def time_pysot(base: Path, root: Path, results: Path, trackers: list[str]) -> float | None:
    pysot = base / "pysot-toolkit"
    if not (pysot / "pysot").is_dir():
        return None
    from tdatrack.data.benchmarks import open_benchmark

    meta = {}
    for s in open_benchmark(root / "NAT2021", with_frames=False):
        gt = [[None if np.isnan(v) else float(v) for v in row] for row in s.gt]
        meta[s.name] = {"video_dir": s.name, "init_rect": gt[0], "attr": [], "gt_rect":
                        [[float("nan") if v is None else v for v in row] for row in gt],
                        "img_names": [str(root / "NAT2021" / "data_seq" / s.name / "000001.jpg")] * len(gt)}
    jroot = root / "pysot_json"
    jroot.mkdir()
    (jroot / "UAV123.json").write_text(json.dumps(meta))
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", PYSOT_DRIVER, str(pysot), str(jroot), str(results), json.dumps(trackers)],
                   check=True, capture_output=True)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--toolkits", type=Path, help="folder holding TDA-Track/ (and pysot-toolkit/)")
    ap.add_argument("--pysot", action="store_true", help="also time pysot-toolkit (needs numba)")
    args = ap.parse_args()
    root = Path(tempfile.mkdtemp(prefix="tdatrack_eval_speed_"))
    try:
        t0 = time.perf_counter()
        bench, results = make_case(root)
        print(f"case: {N_SEQ} sequences x {N_FRAMES} frames x {N_TRACKERS} trackers "
              f"({N_SEQ * N_FRAMES * N_TRACKERS} boxes), written in {time.perf_counter() - t0:.1f} s")
        inproc, fresh, doc = time_ours(bench, results)
        print(f"tdatrack eval (in-process, 3 metrics, files read), median: {inproc:.3f} s")
        print(f"tdatrack eval (fresh python -m tdatrack process):   {fresh:.3f} s")
        best = max(doc["trackers"].items(), key=lambda kv: kv[1]["success"])
        print(f"  best: {best[0]} success {best[1]['success']:.4f} precision {best[1]['precision']:.4f} "
              f"norm precision {best[1]['norm_precision']:.4f}")
        tda = find_tda(args.toolkits)
        if tda is None:
            print("TDA-Track toolkit not found under /work/scratch: no comparison")
        else:
            wall, out = time_tda(tda, root)
            row = [ln for ln in out.splitlines() if best[0] in ln]
            print(f"TDA-Track toolkit tools/eval.py --num 1: {wall:.2f} s  ({wall / inproc:.0f}x ours in-process, "
                  f"{wall / fresh:.1f}x ours as a fresh process)")
            if row:
                print(f"  its row: {row[0].strip()}")
        if args.pysot:
            base = args.toolkits or next((c for c in TOOLKIT_CANDIDATES if (c / "pysot-toolkit").is_dir()), None)
            wall = time_pysot(base, root, results, sorted(doc["trackers"])) if base else None
            if wall is None:
                print("pysot-toolkit not found: no comparison")
            else:
                print(f"pysot-toolkit OPEBenchmark (single process, JIT included): {wall:.2f} s "
                      f"({wall / inproc:.0f}x ours in-process)")
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
