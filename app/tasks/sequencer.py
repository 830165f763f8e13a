"""Waypoint sequencing for tasks: the state machine that the headless task runner and the app's
task panel share. It watches the control loop's cycle records and tells it what to do next.

Per waypoint: set its reference and start; once every section has been within the waypoint's
thresholds for SETTLE_CYCLES consecutive cycles, run its action (gripper close/open) and hold
the shape for wait_s; then the next waypoint. A waypoint that does not settle within timeout_s
pauses the sequence and says so; so does a loop fault. Pause, step and abort come from the
operator. on_cycle runs on the control loop's thread, right after the cycle.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from app.control.loop import CycleRecord, Mode

SETTLE_CYCLES = 3


class TaskState(enum.Enum):
    READY = "ready"
    RUNNING = "running"
    PAUSED = "paused"
    DONE = "done"
    FAILED = "failed"


@dataclass
class Step:
    """One waypoint as the sequencer needs it: its reference features and switching rules."""

    name: str
    reference: np.ndarray | None          # None: resolved by `resolve` when the step starts
    threshold_px: float = 3.0
    threshold_mm: float = 3.0
    timeout_s: float = 20.0
    action: str = "none"
    wait_s: float = 0.0
    payload: object = None                # what `resolve` needs (e.g. the waypoint spec)


@dataclass
class TaskSequencer:
    steps: list[Step]
    loop: object                           # app.control.loop.ControlLoop (submit)
    gripper: object | None = None          # drivers.interfaces.Gripper
    resolve: object = None                 # callable(step, current_bend) -> features (N, 3)
    state: TaskState = TaskState.READY
    index: int = 0
    message: str | None = None
    errors_px: list[float] = field(default_factory=list)
    _phase: str = "idle"                   # idle | servo | hold
    _settled: int = 0
    _started_s: float = 0.0
    _hold_until_s: float = 0.0
    _step_only: bool = False
    _stops_seen: int | None = None         # the loop's Stop count when the sequence last ran

    # -------------------------------------------------------------- operator

    def run(self) -> None:
        if self.state in (TaskState.READY, TaskState.PAUSED) and self.steps:
            self.state, self.message, self._step_only = TaskState.RUNNING, None, False
            self._stops_seen = None

    def step_once(self) -> None:
        """Run the current waypoint, then pause."""
        if self.state in (TaskState.READY, TaskState.PAUSED) and self.steps:
            self.state, self.message, self._step_only = TaskState.RUNNING, None, True
            self._stops_seen = None

    def pause(self, why: str = "paused by the operator") -> None:
        if self.state is TaskState.RUNNING:
            self.state, self.message = TaskState.PAUSED, why
            self._phase = "idle"
            self.loop.submit("stop")

    def abort(self) -> None:
        self.state, self.message, self._phase = TaskState.FAILED, "aborted by the operator", "idle"
        self.loop.submit("stop")

    # -------------------------------------------------------------- loop side

    def on_cycle(self, rec: CycleRecord, now_s: float, bend) -> None:
        if self.state is not TaskState.RUNNING:
            return
        if rec.mode is Mode.FAULT:
            self.pause(f"waypoint {self._name()}: {rec.message}")
            return
        # A Stop since the sequence (re)started pauses it in any phase, a gripper wait
        # included: it is latched until the operator runs the task again.
        if self._stops_seen is None:
            self._stops_seen = rec.stops
        elif rec.stops > self._stops_seen:
            self.pause("stopped by the operator")
            return
        if self._phase == "idle":
            self._begin(now_s, bend)
        elif self._phase == "servo":
            step = self.steps[self.index]
            self._settled = self._settled + 1 if self._within(rec, step) else 0
            if self._settled >= SETTLE_CYCLES:
                self.errors_px.append(float(np.linalg.norm(
                    rec.features[:, :2] - step.reference[:, :2])))
                if step.action in ("close", "open") and self.gripper is not None:
                    report = self.gripper.command(step.action == "close")
                    self.message = f"{step.name}: {report.message}"
                self._phase, self._hold_until_s = "hold", now_s + step.wait_s
            elif now_s - self._started_s > step.timeout_s:
                self.pause(f"waypoint {step.name!r} timed out after {step.timeout_s:g} s")
        if self._phase == "hold" and now_s >= self._hold_until_s - 1e-9:
            self.index += 1
            self._phase = "idle"
            if self.index >= len(self.steps):
                self.state, self.message = TaskState.DONE, "task finished"
            elif self._step_only:
                self.state, self.message = TaskState.PAUSED, "stepped one waypoint"

    def _begin(self, now_s: float, bend) -> None:
        step = self.steps[self.index]
        if step.reference is None:
            try:
                step.reference = self.resolve(step, bend)
            except ValueError as exc:
                self.state, self.message = TaskState.FAILED, str(exc)
                return
        self.loop.submit("set_reference", step.reference)
        self.loop.submit("start")
        self._phase, self._settled, self._started_s = "servo", 0, now_s

    @staticmethod
    def _within(rec: CycleRecord, step: Step) -> bool:
        if rec.reference is None or not np.all(rec.visible) or \
                not np.array_equal(rec.reference, step.reference):
            return False
        duv = np.linalg.norm(rec.features[:, :2] - step.reference[:, :2], axis=1)
        dz = np.abs(np.exp(rec.features[:, 2]) - np.exp(step.reference[:, 2])) * 1e3
        return bool(np.all(duv < step.threshold_px) and np.all(dz < step.threshold_mm))

    def _name(self) -> str:
        return repr(self.steps[self.index].name) if self.index < len(self.steps) else "-"
