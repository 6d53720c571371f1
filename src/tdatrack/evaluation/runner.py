"""`tdatrack test`: run a tracker over a benchmark and write one result file per sequence.

Results go to ``OUT/<name>/<seq>.txt`` (one ``x,y,w,h`` line per frame, line 1 the
GT init box) and per-frame times to ``OUT/<name>/times/<seq>_time.txt``. Each file is
written whole through a temp file and a rename, so a killed run leaves no half
file, and a rerun skips the sequences already finished.
"""

from __future__ import annotations

import json
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from ..data.benchmarks import read_box_files
from ..data.sequence import Sequence
from ..errors import TdaError
from ..models.checkpoint import atomic_write
from ..threads import torch_threads
from ..tracking.factory import tracker_from_checkpoint
from ..tracking.peers import OpenCVTracker
from ..tracking.tracker import Tracker
from .realtime import check_fps, run_sequence_realtime


@dataclass
class TrackerSpec:
    """A picklable recipe for a tracker, so worker processes can build their own."""

    kind: str  # "checkpoint", "onnx" or "peer"
    name: str  # checkpoint path / shipped-model name, ONNX export folder, or peer name
    device: str | None = None
    model_dir: str | None = None
    exact: bool = False
    overrides: dict = field(default_factory=dict)
    precision: str = "fp32"  # torch: fp32/bf16; onnx: fp32/fp16/int8
    provider: str = "cpu"  # onnx: cpu, cuda, tensorrt
    threads: int | None = None  # onnx: intra-op threads (None: one per core)

    def default_result_name(self) -> str:
        if self.kind == "onnx":
            stem = Path(self.name).name
            return stem if self.precision == "fp32" else f"{stem}-{self.precision}"
        if self.kind == "checkpoint" and self.precision != "fp32":
            return f"{Path(self.name).stem}-{self.precision}"
        if self.kind == "peer":
            return self.name.upper() if self.name in ("csrt", "kcf", "mil") else {"nanotrack": "NanoTrack", "vittrack": "ViTTrack"}.get(self.name, self.name)
        return Path(self.name).stem

    def build(self):
        if self.kind == "peer":
            return OpenCVTracker(self.name, self.model_dir)
        if self.kind == "onnx":
            return Tracker.from_onnx(self.name, precision=self.precision, provider=self.provider,
                                     threads=self.threads, **self.overrides)
        # any checkpoint family: TDA-Track/TCTrack (Tracker.from_checkpoint), NanoTrack, TDA-Nano
        return tracker_from_checkpoint(self.name, device=self.device, exact=self.exact, precision=self.precision,
                                       **self.overrides)


def result_path(out: Path, seq: str) -> Path:
    return out / f"{seq}.txt"


def is_finished(out: Path, seq: Sequence) -> bool:
    path = result_path(out, seq.name)
    if not path.is_file():
        return False
    with open(path, "rb") as f:
        return sum(1 for line in f if line.strip()) == len(seq)


def run_sequence(tracker, seq: Sequence, out: Path) -> dict:
    """Track one sequence; returns {"name", "frames", "fps"}."""
    boxes = np.zeros((len(seq), 4))
    times = np.zeros(len(seq))
    init = seq.init_box
    if not all(np.isfinite(init)) or init[2] <= 0 or init[3] <= 0:
        raise TdaError(f"sequence {seq.name!r}: the first ground-truth box {init} is not a valid init box")
    search = getattr(getattr(tracker, "config", None), "search", None)  # peers have none
    if getattr(search, "init_center", "midpoint") == "legacy":
        # the official tools/test.py: the ground truth through get_axis_aligned_bbox, moved by half
        # a pixel, is the init box and frame 1's result
        init = (init[0] + 0.5, init[1] + 0.5, init[2], init[3])
    for i in range(len(seq)):
        image = seq.load_frame(i)
        t0 = time.perf_counter()
        if i == 0:
            tracker.init(image, init)
            box = init
        else:
            box, _ = tracker.track(image)
        times[i] = time.perf_counter() - t0
        boxes[i] = box
    text = "".join(",".join(f"{v:.4f}" for v in b) + "\n" for b in boxes)
    (out / "times").mkdir(parents=True, exist_ok=True)
    atomic_write(out / "times" / f"{seq.name}_time.txt",
                 lambda tmp: Path(tmp).write_text("".join(f"{t:.6f}\n" for t in times)))
    atomic_write(result_path(out, seq.name), lambda tmp: Path(tmp).write_text(text))
    fps = (len(seq) - 1) / times[1:].sum() if len(seq) > 1 and times[1:].sum() > 0 else 0.0
    return {"name": seq.name, "frames": len(seq), "fps": float(fps)}


@contextmanager
def worker_pool(workers: int, initializer, *initargs, threads: int | None = None):
    """A pool of ``workers`` spawned processes, each set up by ``initializer(*initargs, threads)``
    with ``threads`` threads, by default its share of the cores. On an error the queued work is
    cancelled, not run first."""
    threads = threads or max(1, (os.cpu_count() or 1) // workers)
    pool = ProcessPoolExecutor(workers, mp_context=get_context("spawn"),  # torch and fork do not mix
                               initializer=initializer, initargs=(*initargs, threads))
    try:
        yield pool
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()


_WORKER_TRACKER = None


def _worker_init(spec: TrackerSpec, threads: int):
    import torch

    torch.set_num_threads(threads)
    if spec.kind == "onnx" and not spec.threads:  # ONNX Runtime's own pool: the same share of the cores
        import dataclasses

        spec = dataclasses.replace(spec, threads=threads)
    global _WORKER_TRACKER
    _WORKER_TRACKER = spec.build()


def _run_one(tracker, seq: Sequence, out: Path, realtime: float | None) -> dict:
    if realtime:
        return run_sequence_realtime(tracker, seq, out, realtime)
    return run_sequence(tracker, seq, out)


def _worker_run(seq: Sequence, out: str, realtime: float | None = None) -> dict:
    return _run_one(_WORKER_TRACKER, seq, Path(out), realtime)


def run_benchmark(spec: TrackerSpec, sequences: list[Sequence], out: str | Path, name: str | None = None,
                  workers: int = 1, progress: bool = True, log=print, realtime: float | None = None,
                  threads: int | None = None) -> dict:
    """Run ``spec`` over ``sequences``; returns a summary with per-sequence FPS.

    ``threads``: torch threads of each worker process (default: the cores shared out). The
    thread count changes the rounding of the network's sums, so the same ``threads`` gives the
    same boxes whatever ``workers`` is.

    ``realtime``: latency-aware evaluation with the video playing at that many
    frames per second (:mod:`tdatrack.evaluation.realtime`); the default result name
    gets a ``-rt<FPS>`` suffix."""
    from tqdm import tqdm

    if realtime:
        realtime = check_fps(realtime)
    default = spec.default_result_name() + (f"-rt{realtime:g}" if realtime else "")
    out = Path(out) / (name or default)
    out.mkdir(parents=True, exist_ok=True)
    todo = [s for s in sequences if not is_finished(out, s)]
    done = len(sequences) - len(todo)
    if done:
        log(f"{done} of {len(sequences)} sequences already finished in {out}; skipping them")
    results: list[dict] = []
    bar = tqdm(total=len(todo), unit="seq", disable=None if progress else True, desc=out.name)
    if workers <= 1 or len(todo) <= 1:
        tracker = spec.build() if todo else None
        with torch_threads(threads):
            for seq in todo:
                bar.set_postfix_str(seq.name)
                results.append(_run_one(tracker, seq, out, realtime))
                bar.update(1)
    else:
        with worker_pool(workers, _worker_init, spec, threads=threads) as pool:
            futures = {pool.submit(_worker_run, s, str(out), realtime): s for s in todo}
            for fut in as_completed(futures):
                results.append(fut.result())  # a failed sequence stops the run; finished files stay
                bar.update(1)
    bar.close()
    summary_path = out / "speed.json"
    speeds = {}
    if summary_path.is_file():
        try:
            speeds = json.loads(summary_path.read_text())
        except (ValueError, OSError):
            speeds = {}
    speeds.update({r["name"]: r["fps"] for r in results})
    atomic_write(summary_path, lambda tmp: Path(tmp).write_text(json.dumps(speeds, indent=1, sort_keys=True)))
    fps = [v for v in speeds.values() if v > 0]
    return {"out": str(out), "sequences": len(sequences), "ran": len(results),
            "mean_fps": float(np.mean(fps)) if fps else 0.0, "per_sequence_fps": speeds}


def run_trackers(specs: dict[str, TrackerSpec], sequences: list[Sequence], out: str | Path, workers: int = 1,
                 threads: int | None = 1) -> dict[str, dict[str, np.ndarray]]:
    """Each named tracker of ``specs`` over ``sequences`` (:func:`run_benchmark`, quietly; finished
    sequences are not run again), and the boxes it wrote: ``{name: {sequence: (N, 4) x, y, w, h}}``
    -- what a benchmark script evaluates."""
    boxes = {}
    for name, spec in specs.items():
        run_benchmark(spec, sequences, out, name, workers=workers, progress=False, log=lambda *_: None,
                      threads=threads)
        arrays = read_box_files([result_path(Path(out) / name, s.name) for s in sequences])
        boxes[name] = {s.name: a for s, a in zip(sequences, arrays)}
    return boxes
