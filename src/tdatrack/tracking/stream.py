"""Live streaming: always process the newest frame, drop the stale ones.

:class:`LatestFrameReader` reads a frame source in a background thread and keeps
only the newest frame. A camera delivers frames at its own rate; a video file or a
frame folder is paced at ``fps`` to behave like one. The tracking loop calls
:meth:`LatestFrameReader.get`, which returns the newest frame not yet handed out
(waiting for one when the tracker is faster than the source); frames that arrived
while the tracker was busy are dropped and counted. Every frame's arrival time is
kept, so results can be paired latency-aware afterwards
(:func:`tdatrack.evaluation.realtime.pair_latest`).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Iterable

import numpy as np


@dataclass
class StreamFrame:
    index: int  # position in the source
    image: np.ndarray
    arrival: float  # perf_counter() when it arrived
    dropped_before: int  # frames dropped since the previous get()


class LatestFrameReader:
    def __init__(self, frames: Iterable[np.ndarray], fps: float | None = None, clock=time.perf_counter):
        self._frames = iter(frames)
        self._fps = fps
        self._clock = clock
        self._cond = threading.Condition()
        self._latest: StreamFrame | None = None
        self._done = False
        self._stop = False
        self._error: BaseException | None = None
        self._unseen_dropped = 0
        self.dropped = 0
        self.arrivals: list[float] = []
        self.start_time: float | None = None
        self._thread = threading.Thread(target=self._run, name="tdatrack-frames", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            start = None
            for i, image in enumerate(self._frames):
                if self._stop:
                    break
                now = self._clock()
                if start is None:
                    start = self.start_time = now
                if self._fps:  # pace a file like a camera
                    due = start + i / self._fps
                    while now < due and not self._stop:
                        time.sleep(min(due - now, 0.005))
                        now = self._clock()
                with self._cond:
                    if self._latest is not None:  # never handed out: stale
                        self.dropped += 1
                        self._unseen_dropped += 1
                    self.arrivals.append(now)
                    self._latest = StreamFrame(i, image, now, 0)
                    self._cond.notify_all()
        except BaseException as exc:  # surfaced by get()
            self._error = exc
        finally:
            with self._cond:
                self._done = True
                self._cond.notify_all()

    def get(self, timeout: float | None = None) -> StreamFrame | None:
        """The newest frame not handed out yet; None at the end of the source."""
        with self._cond:
            while self._latest is None and not self._done:
                if not self._cond.wait(timeout):
                    return None
            if self._error is not None:
                raise self._error
            frame = self._latest
            if frame is None:
                return None
            self._latest = None
            frame.dropped_before, self._unseen_dropped = self._unseen_dropped, 0
            return frame

    def close(self) -> None:
        self._stop = True
        self._thread.join(timeout=2.0)
