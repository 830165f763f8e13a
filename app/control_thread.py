"""The app's background control thread: the one ControlLoop, on the wall clock, at a fixed rate.

The UI never touches the loop directly: it submits commands (queued, applied at the start of the
next cycle, Stop wins) and reads `latest()`, an immutable snapshot of the last cycle, so that
neither side blocks the other. A cycle that ends after the next one was due is counted as an
overrun and the next cycle starts at once, keeping the schedule; a loop more than a whole period
behind re-anchors its schedule instead of bursting to catch up.
"""

from __future__ import annotations

import queue
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from app.control_loop import ControlLoop, CycleRecord
from app.realtime import request_realtime


@dataclass(frozen=True)
class LoopStatus:
    record: CycleRecord | None
    achieved_rate_hz: float
    overruns: int
    cycles: int
    periods_ms: tuple[float, ...]      # recent cycle start-to-start periods


class ControlThread:
    def __init__(self, loop: ControlLoop, history: int = 600, realtime_priority: int = 0):
        """realtime_priority: SCHED_FIFO priority asked for the control thread (0: normal
        scheduling); `scheduling` says what it got once the thread runs."""
        self.loop = loop
        self.realtime_priority = realtime_priority
        self.scheduling: str | None = None
        self._scheduled = threading.Event()
        self._thread: threading.Thread | None = None
        self._halt = threading.Event()
        self._lock = threading.Lock()
        self._latest: CycleRecord | None = None
        self._starts: deque[float] = deque(maxlen=history)
        self._overruns = 0
        self._cycles = 0
        self._listeners = []
        self._calls: queue.SimpleQueue = queue.SimpleQueue()

    def call_in_loop(self, fn) -> None:
        """Run fn() on the control thread before its next cycle (for what the loop owns, such
        as the simulated world), so that nothing else touches it mid-cycle."""
        self._calls.put(fn)

    def add_listener(self, callback) -> None:
        """callback(record) runs on the control thread after every cycle: keep it short."""
        self._listeners.append(callback)

    def submit(self, command: str, payload=None) -> None:
        self.loop.submit(command, payload)

    def start(self) -> None:
        if self._thread is not None and self._thread.is_alive():
            return
        self._halt.clear()
        self._thread = threading.Thread(target=self._run, name="control-loop", daemon=True)
        self._thread.start()

    def shutdown(self, timeout_s: float = 2.0) -> None:
        """Stop the robot (hold) and end the thread."""
        self.loop.submit("stop")
        self._halt.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        self.loop.actuator.hold()

    def latest(self) -> LoopStatus:
        with self._lock:
            starts = np.array(self._starts)
            record, overruns, cycles = self._latest, self._overruns, self._cycles
        periods = np.diff(starts) * 1e3 if len(starts) > 1 else np.zeros(0)
        recent = periods[-30:]
        rate = 1e3 / float(np.mean(recent)) if len(recent) else 0.0
        return LoopStatus(record, rate, overruns, cycles, tuple(periods.tolist()))

    def wait_scheduled(self, timeout_s: float = 2.0) -> str | None:
        """What scheduling the running thread got (see app.realtime)."""
        self._scheduled.wait(timeout_s)
        return self.scheduling

    def _run(self) -> None:
        self.scheduling = request_realtime(self.realtime_priority)
        self._scheduled.set()
        clock = self.loop.clock
        period = self.loop.settings.period_s
        next_t = clock.now()
        while not self._halt.is_set():
            clock.sleep_until(next_t)
            while not self._calls.empty():
                try:
                    self._calls.get_nowait()()
                except Exception as exc:  # noqa: BLE001 - report, never kill the loop
                    self.loop.message = f"operator action failed: {exc}"
            start = time.perf_counter()
            record = self.loop.step()
            with self._lock:
                self._latest = record
                self._starts.append(start)
                self._cycles += 1
            for callback in self._listeners:
                try:
                    callback(record)
                except Exception:  # noqa: BLE001 - a UI listener must never stop the loop
                    pass
            next_t += period
            now = clock.now()
            if now > next_t:
                with self._lock:
                    self._overruns += 1
                if now > next_t + period:
                    next_t = now
