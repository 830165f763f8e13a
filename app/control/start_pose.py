"""Moving the real robot to a run's start lengths before the loop servoes, under the speed limit.

The simulated robot simply starts there; a real one is wherever the last run left it."""

from __future__ import annotations

import numpy as np

from drivers.interfaces import DeviceError, TendonActuator


def move_to(actuator: TendonActuator, target_m: np.ndarray, max_speed_mps: float, clock,
            period_s: float, tolerance_m: float = 5e-4, settle_s: float = 2.0) -> None:
    """Ramp the setpoint from where the tendons are (measured, else the accepted setpoint) to
    target_m (N, 3), one command a period, no tendon faster than max_speed_mps; then wait until
    the measured lengths are within tolerance_m. DeviceError if they do not get there."""
    target = np.asarray(target_m, float)
    report = actuator.poll()
    here = report.measured_m if report.measured_m is not None else report.accepted_m
    setpoint = np.asarray(here, float)
    step = max_speed_mps * period_s
    t = clock.now()
    while True:
        delta = np.clip(target - setpoint, -step, step)
        setpoint = setpoint + delta
        report = actuator.command(setpoint)
        if report.rejected:
            raise DeviceError(f"moving to the start lengths: {report.reason}")
        t += period_s
        clock.sleep_until(t)
        if not np.any(delta):
            break
    deadline = clock.now() + settle_s
    while True:
        measured = actuator.poll().measured_m
        if measured is None or np.max(np.abs(measured - target)) <= tolerance_m:
            return
        if clock.now() > deadline:
            k, j = np.unravel_index(np.argmax(np.abs(measured - target)), target.shape)
            raise DeviceError(f"section {k + 1} tendon {j + 1} did not reach its start length "
                              f"({measured[k, j]:.4f} m, asked {target[k, j]:.4f} m)")
        t += period_s
        clock.sleep_until(t)
