"""Search the online tracker's hyper-parameters (penalty, window, box learning rate…) on a
validation benchmark, as pysot's hyper-parameter search does for each published tracker.

The official values were tuned for the full network; a different network (a tiny one,
or one fine-tuned at night) keeps its best scale and window settings elsewhere. Tune on
sequences the final test never sees, or the test figure is optimistic.

Each trial tracks every sequence with one set of values (what ``tdatrack test --set`` would
run), its result files kept in ``OUT/trials/<id>/`` (resumable per sequence);
``OUT/trials.csv`` gets one row per finished trial and is rewritten atomically, so a rerun
skips what is done. Trial 0 is always the checkpoint's own values: the gain is measured,
not assumed.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import hashlib
import io
import itertools
import json
import math
from concurrent.futures import as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import RENAMED, TrackConfig, canonical_key, leaves, override
from ..data.benchmarks import read_box_files
from ..devices import resolve_device
from ..errors import TdaError
from ..fileio import atomic_write_text
from ..models.checkpoint import load_checkpoint, save_checkpoint
from ..models.zoo import DEFAULT_TCTRACK, resolve_checkpoint
from ..threads import torch_threads
from . import runner
from .metrics import check_protocol, evaluate_tracker
from .runner import TrackerSpec, _worker_init, is_finished, run_sequence, worker_pool

METRICS = ("success", "precision", "norm_precision")
_LEAVES = leaves(TrackConfig)  # {dotted key under track: type}
# the numeric settings; score_mode and init_center pick a convention, not a search dimension
TUNABLE = tuple(k for k, tp in _LEAVES.items() if tp in (float, float | None))
# those whose default None selects the official behaviour: a trial leaves them out unless it searches them
OPTIONAL = tuple(k for k in TUNABLE if _LEAVES[k] == float | None)
# what a key is when a trial leaves it out
LEFT_OUT = dict.fromkeys(OPTIONAL)


def value(params: dict[str, float], key: str) -> float | None:
    return params.get(key, LEFT_OUT.get(key))


def applied(params: dict[str, float]) -> dict:
    """A trial's values as track settings, every left-out one at its LEFT_OUT value, so one
    trial's values leave no trace in the next."""
    return {**LEFT_OUT, **params}


def value_of(track: TrackConfig, key: str):
    """The value of the dotted ``key`` in ``track``."""
    return functools.reduce(getattr, key.split("."), track)


@dataclass(frozen=True)
class Dimension:
    """One searched parameter: a list of values (grid) or a range (random search)."""

    name: str
    values: tuple[float, ...] = ()
    low: float | None = None
    high: float | None = None
    log: bool = False

    @property
    def is_range(self) -> bool:
        return self.low is not None

    def sample(self, rng: np.random.Generator) -> float:
        if not self.is_range:
            return float(self.values[rng.integers(len(self.values))])
        if self.log:
            return float(math.exp(rng.uniform(math.log(self.low), math.log(self.high))))
        return float(rng.uniform(self.low, self.high))


def parse_dimension(text: str) -> Dimension:
    """``key=v1,v2,…`` (grid), ``key=lo:hi`` or ``key=lo:hi:log`` (random search)."""
    where = f"--space {text!r}"
    if "=" not in text:
        raise TdaError(f"{where}: expected key=v1,v2,... or key=low:high")
    name, raw = (s.strip() for s in text.split("=", 1))
    name = canonical_key(TrackConfig, name[len("track."):] if name.startswith("track.") else name, "--space")
    if name not in TUNABLE:
        raise TdaError(f"{where}: {name!r} is not a tunable tracking parameter (tunable: {', '.join(TUNABLE)})")

    def num(s: str) -> float:
        try:
            v = float(s)
        except ValueError:
            raise TdaError(f"{where}: {s!r} is not a number") from None
        if not math.isfinite(v):
            raise TdaError(f"{where}: {s!r} is not finite")
        return v

    if ":" in raw:
        parts = raw.split(":")
        log = len(parts) == 3 and parts[2].strip() == "log"
        if len(parts) not in (2, 3) or (len(parts) == 3 and not log):
            raise TdaError(f"{where}: a range is low:high or low:high:log")
        low, high = num(parts[0]), num(parts[1])
        if not low < high:
            raise TdaError(f"{where}: the range needs low < high")
        if log and low <= 0:
            raise TdaError(f"{where}: a log range needs low > 0")
        return Dimension(name, low=low, high=high, log=log)
    values = tuple(dict.fromkeys(num(s) for s in raw.split(",") if s.strip()))
    if not values:
        raise TdaError(f"{where}: no values")
    return Dimension(name, values=values)


def parse_space(items: list[str]) -> list[Dimension]:
    dims = [parse_dimension(t) for t in items]
    names = [d.name for d in dims]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup:
        raise TdaError(f"--space names {dup!r} twice")
    if not dims:
        raise TdaError("give at least one --space key=values")
    return dims


def candidates(dims: list[Dimension], trials: int | None = None, seed: int = 0) -> list[dict[str, float]]:
    """Every grid point, or ``trials`` random draws when a dimension is a range (or
    when ``trials`` is given: a random subset of a large grid)."""
    if any(d.is_range for d in dims) or trials is not None:
        if not trials or trials < 1:
            raise TdaError("a range in --space needs --trials N (the number of random draws)")
        rng = np.random.default_rng(seed)
        out: dict[str, dict] = {}
        grid_size = math.prod(len(d.values) for d in dims) if not any(d.is_range for d in dims) else None
        limit = min(trials, grid_size) if grid_size else trials
        while len(out) < limit:
            p = {d.name: round(d.sample(rng), 6) for d in dims}
            out.setdefault(trial_id(p), p)
        return list(out.values())
    return [dict(zip((d.name for d in dims), combo)) for combo in itertools.product(*(d.values for d in dims))]


def trial_id(params: dict[str, float]) -> str:
    """Stable name of a parameter set, so reruns and overlapping spaces share trials."""
    text = json.dumps({k: round(float(v), 6) for k, v in sorted(params.items())})
    return "t" + hashlib.sha1(text.encode()).hexdigest()[:10]


@dataclass
class Trial:
    id: str
    params: dict[str, float]
    success: float
    precision: float
    norm_precision: float
    fps: float

    def score(self, metric: str) -> float:
        return getattr(self, metric)


@dataclass
class TuneResult:
    trials: list[Trial]  # best first
    reference: Trial  # the checkpoint's own values
    metric: str

    @property
    def best(self) -> Trial:
        return self.trials[0]


def _read_csv(path: Path) -> dict[str, Trial]:
    if not path.is_file():
        return {}
    done = {}
    try:
        for i, row in enumerate(csv.DictReader(io.StringIO(path.read_text())), start=2):
            # a folder of an earlier version: the flat names under the current ones
            params = {RENAMED[TrackConfig].get(k, k): v for k, v in json.loads(row["params"]).items()}
            done[row["id"]] = Trial(row["id"], params, float(row["success"]), float(row["precision"]),
                                    float(row["norm_precision"]), float(row["fps"]))
    except (KeyError, ValueError) as exc:
        raise TdaError(f"{path}: line {i} is not a trial row ({exc}); move the file away to start over") from None
    return done


def _write_csv(path: Path, trials: list[Trial]) -> None:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["id", "params", "success", "precision", "norm_precision", "fps"])
    for t in trials:
        w.writerow([t.id, json.dumps(t.params, sort_keys=True), f"{t.success:.6f}", f"{t.precision:.6f}",
                    f"{t.norm_precision:.6f}", f"{t.fps:.2f}"])
    atomic_write_text(path, buf.getvalue())


def _track(tracker, params: dict, seq, out: Path) -> None:
    tracker.config = override(tracker.config, applied(params))  # read at every init and frame
    run_sequence(tracker, seq, out)


def _worker_task(tid: str, params: dict, seq, out: str) -> str:
    _track(runner._WORKER_TRACKER, params, seq, Path(out))  # built by runner._worker_init
    return tid


def _check_folder(out: Path, checkpoint: str, sequences, protocol: str) -> None:
    """A work folder holds the trials of one checkpoint on one benchmark under one protocol:
    scores of another would rank as if comparable."""
    digest = hashlib.sha256(Path(checkpoint).read_bytes()).hexdigest()
    # frame folders as well as names: a synth benchmark's day and night halves share names and GT
    folders = sorted({str(Path(s.frames[0]).resolve().parent) for s in sequences if s.frames})
    key = {"checkpoint_sha256": digest, "sequences": [s.name for s in sequences], "frames": folders,
           "protocol": protocol}
    marker = out / "tune.json"
    if marker.is_file():
        try:
            old = json.loads(marker.read_text())
        except ValueError:
            raise TdaError(f"{marker} is not JSON; move it away to start over") from None
        for k, what in (("checkpoint_sha256", "another checkpoint"), ("sequences", "other sequences"),
                        ("frames", "other frames (another benchmark folder)"), ("protocol", "another protocol")):
            if old.get(k) != key[k]:
                raise TdaError(f"{out} holds the trials of {what}; give another --out")
        return
    atomic_write_text(marker, json.dumps({**key, "checkpoint": str(checkpoint)}, indent=1))


def _mean_fps(folder: Path, names: list[str]) -> float:
    fps = []
    for n in names:
        t = np.loadtxt(folder / "times" / f"{n}_time.txt", ndmin=1)
        if len(t) > 1 and t[1:].sum() > 0:
            fps.append((len(t) - 1) / t[1:].sum())
    return float(np.mean(fps)) if fps else 0.0


def tune(checkpoint: str, sequences, space: list[Dimension], out: str | Path, *, trials: int | None = None,
         seed: int = 0, metric: str = "success", protocol: str = "tda", workers: int = 1,
         device: str | None = None, log=print, progress: bool = True, threads: int | None = None) -> TuneResult:
    """Run every candidate of ``space`` over ``sequences``; trials sorted best first.
    ``threads``: torch threads per process (default: the cores shared out; see
    :func:`~tdatrack.evaluation.runner.run_benchmark`).

    One tracker per process for the whole search (a trial only swaps its config), and with
    ``workers`` > 1 one pool fed every (trial, sequence) pair, so no core idles between trials."""
    from tqdm import tqdm

    if metric not in METRICS:
        raise TdaError(f"--metric must be one of {', '.join(METRICS)}, got {metric!r}")
    check_protocol(protocol)
    if not sequences:
        raise TdaError("no sequences to tune on")
    path = str(resolve_checkpoint(checkpoint, default=DEFAULT_TCTRACK))
    own = load_checkpoint(path)[1].track
    resolve_device(device)  # a bad --device fails here, not in a worker
    # a trial is a whole set of tunable values (the unsearched ones the checkpoint's), so searches
    # over different keys in one folder recognise the configurations they share
    # (an optional value at None stays out, so trial names do not change when one is added)
    reference = {k: float(value_of(own, k)) for k in TUNABLE if value_of(own, k) is not None}
    params_of = {trial_id(p): p for p in [reference] + [{**reference, **p} for p in candidates(space, trials, seed)]}
    index = {tid: k for k, tid in enumerate(params_of)}

    out = Path(out)
    _check_folder(out, path, sequences, protocol)
    csv_path = out / "trials.csv"
    done = _read_csv(csv_path)
    names = [s.name for s in sequences]
    gts = [s.gt for s in sequences]
    absent = [getattr(s, "absent", None) for s in sequences]
    cache: dict = {}
    pending = {tid: [s for s in sequences if not is_finished(out / "trials" / tid, s)]
               for tid in params_of if tid not in done}
    for tid in pending:
        (out / "trials" / tid).mkdir(parents=True, exist_ok=True)

    def finish(tid: str) -> None:
        params = params_of[tid]
        folder = out / "trials" / tid
        preds = read_box_files([folder / f"{n}.txt" for n in names], 4, "result")
        r = evaluate_tracker(tid, gts, preds, protocol, names, absent, _cache=cache)
        trial = Trial(tid, params, r.success(), r.precision(), r.norm_precision(), _mean_fps(folder, names))
        label = ", ".join(f"{d.name}={value(params, d.name):g}" if value(params, d.name) is not None
                          else f"{d.name}=official" for d in space)
        own_tag = " (the checkpoint's own values)" if index[tid] == 0 else ""
        log(f"trial {index[tid] + 1}/{len(params_of)}{own_tag}: {label}: success {trial.success:.3f}  "
            f"precision {trial.precision:.3f}  norm. precision {trial.norm_precision:.3f}")
        done[tid] = trial
        _write_csv(csv_path, list(done.values()))

    tasks = [(tid, s) for tid, seqs in pending.items() for s in seqs]
    for tid in [t for t, seqs in pending.items() if not seqs]:
        finish(tid)  # every sequence finished by an interrupted run: only its score is missing
    left = {tid: len(seqs) for tid, seqs in pending.items() if seqs}
    bar = tqdm(total=len(tasks), unit="seq", desc="tune", disable=None if progress else True)

    def completed(tid: str) -> None:
        bar.update(1)
        left[tid] -= 1
        if not left[tid]:
            finish(tid)

    spec = TrackerSpec("checkpoint", path, device=device)
    if tasks and (workers <= 1 or len(tasks) == 1):
        tracker = spec.build()
        with torch_threads(threads):
            for tid, seq in tasks:
                _track(tracker, params_of[tid], seq, out / "trials" / tid)
                completed(tid)
    elif tasks:
        with worker_pool(workers, _worker_init, spec, threads=threads) as pool:
            futures = [pool.submit(_worker_task, tid, params_of[tid], seq, str(out / "trials" / tid))
                       for tid, seq in tasks]  # in trial order: trials finish one after another
            for fut in as_completed(futures):
                completed(fut.result())  # a failed sequence stops the search; finished trials stay
    bar.close()
    # every trial of the folder competes: a coarse grid then a finer one rank together
    ranked = sorted(done.values(), key=lambda t: (-t.score(metric), t.id))
    return TuneResult(ranked, done[trial_id(reference)], metric)


def save_tuned(checkpoint: str, params: dict[str, float], target: str | Path, note: dict | None = None) -> Path:
    """A copy of ``checkpoint`` whose recorded tracking hyper-parameters are ``params``."""
    state, config, meta = load_checkpoint(resolve_checkpoint(checkpoint, default=DEFAULT_TCTRACK))
    config = dataclasses.replace(config, track=override(config.track, params))
    return save_checkpoint(target, state, config, {**meta, "tuned": {"params": params, **(note or {})}})


def changed(params: dict[str, float], reference: dict[str, float]) -> dict[str, float]:
    """The values of ``params`` that differ from ``reference``."""
    def num(p, k):
        v = value(p, k)
        return math.nan if v is None else v

    # the reference's keys too: a trial that leaves an optional value out sets it to LEFT_OUT
    return {k: value(params, k) for k in dict.fromkeys([*params, *reference])
            if not math.isclose(num(params, k), num(reference, k), abs_tol=1e-9)}


def format_trials(result: TuneResult, top: int = 10) -> str:
    keys = [k for k in TUNABLE if len({value(t.params, k) for t in result.trials}) > 1]  # what varies
    head = ["trial"] + keys + ["success", "prec@20", "norm.p"]
    rows = []
    for t in result.trials[:top]:
        tag = t.id + (" *" if t.id == result.reference.id else "")
        rows.append([tag] + [f"{value(t.params, k):g}" if value(t.params, k) is not None else "-" for k in keys]
                    + [f"{t.success:.3f}", f"{t.precision:.3f}", f"{t.norm_precision:.3f}"])
    widths = [max(len(r[i]) for r in rows + [head]) for i in range(len(head))]
    line = lambda r: "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths)))
    return "\n".join([line(head), "-" * len(line(head))] + [line(r) for r in rows])
