"""`kill` (SIGTERM) on a command with a worker pool: the workers end with it."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads /proc (Linux)")


def _status(pid, key: str) -> str | None:
    """A field of /proc/PID/status; None once the process is gone."""
    try:
        lines = Path(f"/proc/{pid}/status").read_text().splitlines()
    except OSError:
        return None
    return next((line.split(None, 1)[1] for line in lines if line.startswith(key + ":")), None)


def _pool_workers(pid: int) -> list[int]:
    found = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or _status(d.name, "PPid") != str(pid):
            continue
        try:
            if b"spawn_main" in (d / "cmdline").read_bytes():
                found.append(int(d.name))
        except OSError:
            continue
    return found


def _alive(pid: int) -> bool:
    state = _status(pid, "State")
    return state is not None and not state.startswith("Z")  # a zombie has ended


def test_sigterm_ends_the_worker_pool(tmp_path):
    # stderr to a file: the workers inherit it, and a pipe would stay open while they live
    err_file = open(tmp_path / "stderr.txt", "w")
    proc = subprocess.Popen([sys.executable, "-m", "tdatrack", "synth", str(tmp_path / "out"), "--sequences", "8",
                             "--frames", "150", "--size", "320x180", "--domain", "night", "--workers", "2"],
                            stdout=subprocess.DEVNULL, stderr=err_file)
    try:
        deadline = time.monotonic() + 120
        workers = []
        while len(workers) < 2 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.2)
            workers = _pool_workers(proc.pid)
        assert len(workers) == 2, "the pool never started"
        os.kill(proc.pid, signal.SIGTERM)
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
        err_file.close()
    err = (tmp_path / "stderr.txt").read_text()
    deadline = time.monotonic() + 30
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.2)
    left = [w for w in workers if _alive(w)]
    for w in left:  # no orphans from a failing run
        os.kill(w, signal.SIGKILL)
    assert not left, "pool workers outlived the command"
    assert proc.returncode == 143
    assert err.strip().splitlines()[-1] == "terminated" and "Traceback" not in err
