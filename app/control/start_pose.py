"""Moving the real robot to a run's start lengths before the loop servoes, under the speed limit,
open loop: one command a period, paced by the one scheduler (app.control.thread), which also
watches it (a stuck transfer holds the robot) and lets a Stop end it.

The simulated robot simply starts there; a real one is wherever the last run left it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.control.scheduling import Scheduling, control_thread
from app.control.thread import ControlThread
from drivers.interfaces import DeviceError, TendonActuator


@dataclass(frozen=True)
class RampSettings:
    period_s: float


@dataclass(frozen=True)
class RampRecord:
    time_s: float
    phase: str               # "ramp" (commanding) | "settle" (waiting for the measured lengths)


class StartPoseRamp:
    """What the scheduler paces to move to a pose: the setpoint ramped from where the tendons
    are (measured, else the accepted setpoint) to target_m (N, 3), no tendon faster than
    max_speed_mps; then, where the actuator measures, a wait of at most settle_s until the
    measured lengths are within tolerance_m. `done` once there or failed (`error`)."""

    def __init__(self, actuator: TendonActuator, target_m, max_speed_mps: float, clock,
                 period_s: float, tolerance_m: float = 5e-4, settle_s: float = 2.0):
        self.actuator = actuator
        self.clock = clock
        self.settings = RampSettings(period_s)
        self.target = np.asarray(target_m, float)
        self.step_m = max_speed_mps * period_s
        self.tolerance_m = tolerance_m
        self.settle_s = settle_s
        self.setpoint: np.ndarray | None = None
        self.phase = "ramp"
        self.deadline_s: float | None = None
        self.done = False
        self.error: BaseException | None = None

    def submit(self, command: str, payload=None) -> None:
        if command == "stop":
            self._fail(DeviceError("moving to the start lengths: stopped"))
        elif command == "fault":
            self._fail(DeviceError(f"moving to the start lengths: {payload}"))

    def fault(self, reason: str) -> None:
        self._fail(DeviceError(f"moving to the start lengths: {reason}"))

    def _fail(self, error: BaseException) -> None:
        if not self.done:
            self.done, self.error = True, error

    def step(self) -> RampRecord:
        """One period. Never raises: a device error ends the ramp with that error."""
        now = self.clock.now()
        if self.done:
            return RampRecord(now, self.phase)
        try:
            if self.phase == "ramp":
                self._ramp()
            else:
                self._settle(now)
        except Exception as exc:  # noqa: BLE001 - handed to move_to's caller
            self._fail(exc)
        return RampRecord(now, self.phase)

    def _ramp(self) -> None:
        if self.setpoint is None:
            self.actuator.resume()       # the operator asked for this move, as a Start does
            report = self.actuator.poll()
            here = report.measured_m if report.measured_m is not None else report.accepted_m
            self.setpoint = np.asarray(here, float)
        delta = np.clip(self.target - self.setpoint, -self.step_m, self.step_m)
        self.setpoint = self.setpoint + delta
        report = self.actuator.command(self.setpoint)
        if report.held:
            raise DeviceError("moving to the start lengths: stopped")
        if report.rejected:
            raise DeviceError(f"moving to the start lengths: {report.reason}")
        if not np.any(delta):
            self.phase = "settle"

    def _settle(self, now: float) -> None:
        if self.deadline_s is None:
            self.deadline_s = now + self.settle_s
        measured = self.actuator.poll().measured_m
        if measured is None or np.max(np.abs(measured - self.target)) <= self.tolerance_m:
            self.done = True
            return
        if now > self.deadline_s:
            k, j = np.unravel_index(np.argmax(np.abs(measured - self.target)),
                                    self.target.shape)
            raise DeviceError(f"section {k + 1} tendon {j + 1} did not reach its start length "
                              f"({measured[k, j]:.4f} m, asked {self.target[k, j]:.4f} m)")


def move_to(actuator: TendonActuator, target_m: np.ndarray, max_speed_mps: float, clock,
            period_s: float, tolerance_m: float = 5e-4, settle_s: float = 2.0, *,
            scheduling: Scheduling) -> None:
    """Ramp to target_m (StartPoseRamp) on the scheduler and wait for it (at the run's
    real-time priority on the wall clock: app.control.scheduling). DeviceError if the tendons
    do not get there (or the actuator refuses, or a Stop ends it)."""
    ramp = StartPoseRamp(actuator, target_m, max_speed_mps, clock, period_s, tolerance_m,
                         settle_s)
    control_thread(ramp, scheduling).run(until=lambda _rec: ramp.done)
    if ramp.error is not None:
        raise ramp.error


def look_before_moving(thread: ControlThread, looks: int = 10) -> None:
    """Idle cycles of the loop (it looks and polls, it commands nothing) until the camera has
    checked the spools' turns (app.control.turn_check), at most `looks`: DeviceError naming the
    servos when a turn contradicts the camera, before a ramp moves anything on a wrong turn."""
    check = thread.loop.turn_check
    for _ in range(looks):
        if check.passed or check.problem is not None:
            break
        thread.run(cycles=1)
    if check.problem is not None:
        raise DeviceError(check.problem)
