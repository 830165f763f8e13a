"""The app's background control thread: the one ControlLoop, on the wall clock, at a fixed rate.

The UI never touches the loop directly: it submits commands (queued, applied at the start of the
next cycle, Stop wins) and reads `latest()`, an immutable snapshot of the last cycle, so that
neither side blocks the other. A cycle that ends after the next one was due is counted as an
overrun and the next cycle starts at once, keeping the schedule; a loop more than a whole period
behind re-anchors its schedule instead of bursting to catch up.

Nothing kills the thread: an exception in a listener or in a queued call becomes FAULT (the
loop holds) with its reason. Stop is out of band: stop_now() queues the Stop, which also stops
the cycle in flight from commanding, and calls the actuator's hold from the caller's thread at
once (the drivers' hold is thread-safe). A watchdog notices a cycle that has not finished for
three periods (a driver stuck in I/O), holds out of band, says so, and faults the loop.
"""

from __future__ import annotations

import queue
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from app.control.loop import ControlLoop, CycleRecord
from app.control.realtime import request_realtime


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
        self._cycle_started: float | None = None   # perf_counter at the start of a cycle
        self.stuck: str | None = None               # what the watchdog saw, while it lasts
        self._watchdog: threading.Thread | None = None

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

    def stop_now(self) -> str | None:
        """The operator's Stop, out of band: queued (latched until Start) and the actuator held
        from this thread now. Returns why the immediate hold failed, or None."""
        self.loop.submit("stop")
        try:
            self.loop.actuator.hold()
        except Exception as exc:  # noqa: BLE001 - the queued Stop still stands
            return f"{type(exc).__name__}: {exc}"
        return None

    def shutdown(self, timeout_s: float = 2.0) -> str | None:
        """Stop the robot (hold) and end the thread. Returns why the hold failed, or None."""
        self.loop.submit("stop")
        self._halt.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        if self._watchdog is not None:
            self._watchdog.join(timeout_s)
        try:
            self.loop.actuator.hold()
        except Exception as exc:  # noqa: BLE001 - report, the devices still close
            return f"{type(exc).__name__}: {exc}"
        return None

    def _watch(self) -> None:
        period = self.loop.settings.period_s
        limit = 3 * period
        held_for = None
        while not self._halt.wait(period / 2):
            started = self._cycle_started
            if started is None:
                continue
            late = time.perf_counter() - started
            if late > limit and held_for != started:
                held_for = started
                why = (f"the control loop has not finished a cycle for {late * 1e3:.0f} ms (a "
                       "driver stuck in I/O?): the robot holds")
                self.stuck = why
                failed = self.stop_now()
                self.loop.submit("fault", why if failed is None else
                                 f"{why}; the hold failed too ({failed})")

    def latest(self) -> LoopStatus:
        with self._lock:
            starts = np.array(self._starts)
            record, overruns, cycles = self._latest, self._overruns, self._cycles
        periods = np.diff(starts) * 1e3 if len(starts) > 1 else np.zeros(0)
        recent = periods[-30:]
        rate = 1e3 / float(np.mean(recent)) if len(recent) else 0.0
        return LoopStatus(record, rate, overruns, cycles, tuple(periods.tolist()))

    def wait_scheduled(self, timeout_s: float = 2.0) -> str | None:
        """What scheduling the running thread got (see app.control.realtime)."""
        self._scheduled.wait(timeout_s)
        return self.scheduling

    def _run(self) -> None:
        self.scheduling = request_realtime(self.realtime_priority)
        # Started from here, the watchdog has the control thread's priority: a busy PC cannot
        # starve the thread that watches for a stuck cycle.
        self._watchdog = threading.Thread(target=self._watch, name="control-watchdog",
                                          daemon=True)
        self._watchdog.start()
        self._scheduled.set()
        clock = self.loop.clock
        period = self.loop.settings.period_s
        next_t = clock.now()
        while not self._halt.is_set():
            clock.sleep_until(next_t)
            start = time.perf_counter()
            self._cycle_started = start
            while not self._calls.empty():
                try:
                    self._calls.get_nowait()()
                except Exception as exc:  # noqa: BLE001 - the loop holds, and says why
                    self.loop.fault(f"operator action failed: {type(exc).__name__}: {exc}")
            record = self.loop.step()
            for callback in self._listeners:
                try:
                    callback(record)
                except Exception as exc:  # noqa: BLE001 - a listener must never stop the loop
                    self.loop.fault(f"a listener of the control loop failed: "
                                    f"{type(exc).__name__}: {exc}")
            self._cycle_started = None
            self.stuck = None
            with self._lock:
                self._latest = record
                self._starts.append(start)
                self._cycles += 1
            next_t += period
            now = clock.now()
            if now > next_t:
                with self._lock:
                    self._overruns += 1
                if now > next_t + period:
                    next_t = now
