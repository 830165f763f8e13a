"""The one scheduler: a control thread that paces a loop at a fixed rate, for the app, every
headless run (`experiment`, `task`, `compare`, `paper`), calibration and the ramp to a start
pose. They differ only in the clock, in who sends the commands and in how they wait.

The clock decides how it paces. On the wall clock (devices, the app) a cycle that ends after the
next one was due is an overrun and the next cycle starts at once, keeping the schedule; a loop
more than a whole period behind re-anchors its schedule instead of bursting to catch up. On the
simulated clock (headless runs on simulated devices) time stands still during a cycle and the
thread runs as fast as the machine allows; a cycle whose wall time exceeds the period is counted
as the overrun it would be on the wall clock.

The simulated world (a plant, its camera) advances in the scheduler's clock step, before the
cycle (`world_step`, from app.devices): the plant's physics and the camera's render are reported
as the record's sim_ms, outside the cycle's stages, so that a cycle's figures (detect, estimate,
control) mean the same on every plant and on hardware.

The UI never touches the loop directly: it submits commands (queued, applied at the start of the
next cycle, Stop wins) and reads `latest()`, an immutable snapshot of the last cycle, so that
neither side blocks the other. A headless runner calls `run()`, which paces the same thread and
waits for it.

Nothing kills the thread: an exception in a listener or in a queued call becomes FAULT (the
loop holds) with its reason. Stop is out of band: stop_now() latches the actuator (no command
passes from then), queues the Stop, and holds on a thread of its own, waiting for it no more
than STOP_WAIT_S (the drivers' hold is thread-safe; a stuck transfer delays the hold, never the
caller). A watchdog notices a cycle that has not finished for
three periods (a driver stuck in I/O), holds out of band, says so, and faults the loop; on a
simulated clock, whose time stands still while a cycle runs, one stuck for 10 s of wall time
(a hang, not a slow host).
"""

from __future__ import annotations

import dataclasses
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from app.control.realtime import request_realtime

SIMULATED_STUCK_S = 10.0
# The longest the operator's Stop waits for the hold's confirmation before it returns (the
# latch is immediate; the hold goes on without the caller): a UI callback stays responsive.
STOP_WAIT_S = 0.04
# How long a slow operation while the robot holds (the loop's `slow_operation`: Recover) may
# keep a cycle before the watchdog counts it stuck.
MAINTENANCE_LIMIT_S = 10.0


@dataclass(frozen=True)
class LoopStatus:
    record: object | None                  # the last cycle's record (CycleRecord for a loop)
    achieved_rate_hz: float
    overruns: int
    cycles: int
    periods_ms: tuple[float, ...]      # recent cycle start-to-start periods


class ControlThread:
    def __init__(self, loop, history: int = 600, realtime_priority: int = 0,
                 world_step: Callable[[float], None] | None = None,
                 stuck_wall_s_simulated: float = SIMULATED_STUCK_S):
        """loop: what is paced, an app.control.loop.ControlLoop or anything with its `clock`,
        `settings.period_s`, `step()`, `submit(command)`, `fault(reason)` and `actuator`.
        realtime_priority: SCHED_FIFO priority asked for the control thread (0: normal
        scheduling); `scheduling` says what it got once the thread runs. world_step(t): advance
        the simulated world to the clock's time t before each cycle (None on hardware).
        stuck_wall_s_simulated: on a simulated clock, the wall time after which a cycle counts
        as stuck (on the wall clock: three periods)."""
        self.loop = loop
        self.realtime_priority = realtime_priority
        self.world_step = world_step
        self.stuck_wall_s_simulated = stuck_wall_s_simulated
        self.scheduling: str | None = None
        self._scheduled = threading.Event()
        self._thread: threading.Thread | None = None
        self._halt = threading.Event()
        self._lock = threading.Lock()
        self._latest = None
        self._starts: deque[float] = deque(maxlen=history)
        self._overruns = 0
        self._cycles = 0
        self._listeners = []
        self._calls: queue.SimpleQueue = queue.SimpleQueue()
        self._cycle_started: float | None = None   # perf_counter at the start of a cycle
        self.stuck: str | None = None               # what the watchdog saw, while it lasts
        self.died: str | None = None                # why the thread ended by itself, if it did
        self._watchdog: threading.Thread | None = None
        self._anchor_s: float | None = None         # the schedule: cycle k at anchor + k period
        self._k = 0
        self._limit: int | None = None              # run(): cycles left, and when to end
        self._until: Callable | None = None
        self._crashed: BaseException | None = None
        self._stopper: tuple | None = None          # (done, result) of the Stop's hold
        # on_scheduled(scheduling): told once, when the thread first runs (app.control.scheduling)
        self.on_scheduled: Callable[[str], None] | None = None
        self._told_scheduling = False

    @property
    def clock(self):
        return self.loop.clock

    @property
    def period_s(self) -> float:
        return self.loop.settings.period_s

    def call_in_loop(self, fn) -> None:
        """Run fn() on the control thread before its next cycle (for what the loop owns, such
        as the simulated world), so that nothing else touches it mid-cycle."""
        self._calls.put(fn)

    def flush_calls(self, timeout_s: float = 1.0) -> bool:
        """Wait until the running thread has run every call queued so far (call_in_loop).
        False if it did not within timeout_s (a stuck cycle), or no thread runs."""
        if self._thread is None or not self._thread.is_alive() or \
                threading.current_thread() is self._thread:
            return False
        done = threading.Event()
        self.call_in_loop(done.set)
        return done.wait(timeout_s)

    def add_listener(self, callback) -> None:
        """callback(record) runs on the control thread after every cycle: keep it short."""
        self._listeners.append(callback)

    def remove_listener(self, callback) -> None:
        self._listeners.remove(callback)

    def submit(self, command: str, payload=None) -> None:
        self.loop.submit(command, payload)

    def start(self) -> None:
        """Run the thread in the background until shutdown()."""
        if self._thread is not None and self._thread.is_alive():
            return
        self._halt.clear()
        self._scheduled.clear()
        self._thread = threading.Thread(target=self._run, name="control-loop", daemon=True)
        self._thread.start()

    def run(self, cycles: int | None = None, until: Callable | None = None) -> int:
        """Pace the loop until `cycles` cycles have run or until(record) is true after a cycle
        (its listeners have seen it), and wait for it; the next run() keeps the schedule.
        Returns the cycles run. Ctrl-C (KeyboardInterrupt) while waiting holds the robot, ends
        the thread and is raised again."""
        if self._thread is not None and self._thread.is_alive():
            raise RuntimeError("the control thread is already running")
        self._limit, self._until, self._crashed = cycles, until, None
        before = self._cycles
        self.start()
        try:
            while self._thread.is_alive():
                self._thread.join(0.1)
        except KeyboardInterrupt:
            self.shutdown()
            raise
        finally:
            self._limit = self._until = None
        if self._watchdog is not None:
            self._watchdog.join()
        if self._crashed is not None:
            raise self._crashed
        return self._cycles - before

    def stop_now(self, wait_s: float = STOP_WAIT_S) -> str | None:
        """The operator's Stop, out of band: the actuator latched at once (no command passes
        from now), the Stop queued for the loop (latched until Start), and the hold done on a
        thread of its own, waited for at most wait_s: the caller (a UI callback) never waits
        on the bus, even while a transfer is stuck for seconds. Returns why the hold failed or
        is still waiting for the device, or None when it was confirmed in time."""
        # Queued first, latched second: a Start queued before this Stop is then refused by the
        # loop (app.control.loop.ControlLoop.submit), so it cannot clear this latch.
        self.loop.submit("stop")
        self.loop.actuator.latch()
        with self._lock:
            stopper = self._stopper
            if stopper is None or stopper[0].is_set():
                done, result = threading.Event(), {}

                def hold() -> None:
                    result["failed"] = self._stop_actuator()
                    done.set()

                stopper = self._stopper = (done, result)
                threading.Thread(target=hold, name="stop-hold", daemon=True).start()
        done, result = stopper
        if done.wait(wait_s):
            return result["failed"]
        return (f"the device is busy (a transfer in progress for over {wait_s * 1e3:.0f} ms): "
                "commands are refused now, and the hold follows as soon as the device is free")

    def _stop_actuator(self, timeout_s: float | None = None) -> str | None:
        """Latch and hold the actuator (drivers.interfaces.TendonActuator.stop): why that
        failed, or None."""
        try:
            self.loop.actuator.stop(timeout_s)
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
        return self._stop_actuator(timeout_s)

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

    # ------------------------------------------------------------------ the thread

    def _watch(self) -> None:
        period = self.period_s
        # On a simulated clock no time passes while a cycle runs, so a slow host endangers
        # nothing: only a cycle stuck for seconds (a hang) is a fault there.
        limit = (3 * period if getattr(self.clock, "real_time", True)
                 else max(3 * period, self.stuck_wall_s_simulated))
        held_for = slow_cycle = None
        while not self._halt.wait(period / 2):
            started = self._cycle_started
            if started is None:
                continue
            late = time.perf_counter() - started
            # A slow operation the loop does while the robot holds (Recover's reboots, ~0.3 s
            # a servo) is allowed its own limit: it is no driver stuck in I/O. The whole cycle
            # that ran one keeps it: the cycle's rest comes after the operation (seen: a
            # reboot answered after 0.35 s, then the cycle called stuck at 420 ms).
            if getattr(self.loop, "slow_operation", None):
                slow_cycle = started
            slow = slow_cycle == started
            if late > (MAINTENANCE_LIMIT_S if slow else limit) and held_for != started:
                held_for = started
                why = (f"the control loop has not finished a cycle for {late * 1e3:.0f} ms (a "
                       "driver stuck in I/O?): the robot holds")
                self.stuck = why
                # The fault first: whatever the hold meets (a transfer that owns the bus), the
                # loop faults at its next cycle; the hold waits for the device one period.
                self.loop.submit("fault", why)
                self.loop.submit("stop")
                failed = self._stop_actuator(timeout_s=period)
                if failed is not None:
                    self.stuck = f"{why}; the hold failed too ({failed})"

    def _run(self) -> None:
        self.scheduling = request_realtime(self.realtime_priority)
        if self.on_scheduled is not None and not self._told_scheduling:
            self._told_scheduling = True        # once a thread object, not once a run()
            try:
                self.on_scheduled(self.scheduling)
            except Exception:  # noqa: BLE001 - a message's failure must not stop the thread
                pass
        # Started from here, the watchdog has the control thread's priority: a busy PC cannot
        # starve the thread that watches for a stuck cycle.
        self._watchdog = threading.Thread(target=self._watch, name="control-watchdog",
                                          daemon=True)
        self._watchdog.start()
        self._scheduled.set()
        try:
            while not self._halt.is_set() and self._limit != 0:
                record = self._cycle()
                if self._limit is not None:
                    self._limit -= 1
                if self._until is not None and self._until(record):
                    break
        except BaseException as exc:  # noqa: BLE001 - a runner's `until` failed: tell run()
            self._crashed = exc
            # Nothing paces the loop from here: hold, and say so (the app shows it to every
            # browser; run() raises it).
            self.died = f"{type(exc).__name__}: {exc}"
            failed = self._stop_actuator(timeout_s=self.period_s)
            if failed is not None:
                self.died += f"; the hold failed too ({failed})"
        finally:
            if self._limit is not None or self._until is not None:
                self._halt.set()          # a run() ends here: so does its watchdog

    def _cycle(self):
        clock, period = self.clock, self.period_s
        if self._anchor_s is None:
            self._anchor_s, self._k = clock.now(), 0
        clock.sleep_until(self._anchor_s + self._k * period)
        sim_ms = None
        if self.world_step is not None:
            tic = time.perf_counter()
            try:
                self.world_step(clock.now())
            except Exception as exc:  # noqa: BLE001 - the loop holds, and says why
                self.loop.fault(f"the simulated world failed: {type(exc).__name__}: {exc}")
            sim_ms = (time.perf_counter() - tic) * 1e3
        start = time.perf_counter()
        self._cycle_started = start
        while not self._calls.empty():
            try:
                self._calls.get_nowait()()
            except Exception as exc:  # noqa: BLE001 - the loop holds, and says why
                self.loop.fault(f"operator action failed: {type(exc).__name__}: {exc}")
        tic = time.perf_counter()
        record = self.loop.step()
        stepped_ms = (time.perf_counter() - tic) * 1e3
        if hasattr(record, "timings_ms"):
            # What the step took outside its stages: the camera's read.
            record = dataclasses.replace(
                record, read_ms=stepped_ms - sum(record.timings_ms.values()), sim_ms=sim_ms)
        for callback in self._listeners:
            try:
                callback(record)
            except Exception as exc:  # noqa: BLE001 - a listener must never stop the loop
                self.loop.fault(f"a listener of the control loop failed: "
                                f"{type(exc).__name__}: {exc}")
        self._cycle_started = None
        self.stuck = None
        self._k += 1
        next_t = self._anchor_s + self._k * period
        now = clock.now()
        overrun = (now > next_t if getattr(clock, "real_time", True)
                   else time.perf_counter() - start > period)
        with self._lock:
            self._latest = record
            self._starts.append(start)
            self._cycles += 1
            self._overruns += overrun
        if now > next_t + period:
            self._anchor_s, self._k = now, 0
        return record
