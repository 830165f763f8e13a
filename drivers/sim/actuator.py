"""Simulated tendon actuator: the twin of a motor board that takes length setpoints."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from drivers.interfaces import STOPPED, ActuatorReport, DeviceError, DeviceLifecycle
from drivers.sim.plant import SimPlant


class SimTendonActuator(DeviceLifecycle):
    """Implements drivers.interfaces.TendonActuator. The world is advanced to the clock's time
    before a new setpoint takes effect, so the old one acts until then."""

    def __init__(self, world: SimPlant, now: Callable[[], float]):
        self._world = world
        self._now = now
        self._stopped = False

    @property
    def sections(self) -> int:
        return self._world.params.sections

    def command(self, setpoint_m: np.ndarray) -> ActuatorReport:
        p = self._world.params
        req = np.asarray(setpoint_m, float)
        if req.shape != p.lengths_shape or not np.all(np.isfinite(req)):
            return ActuatorReport(self.accepted(), False, True,
                                  f"setpoint must be finite with shape {p.lengths_shape}")
        clipped = np.clip(req, p.length_min_m, p.length_max_m)
        with self._world.lock:
            if self._stopped:
                return ActuatorReport(self.accepted(), False, False, STOPPED, held=True)
            self._world.advance_to(self._now())
            self._world.set_setpoint(clipped)
        was_clipped = bool(np.any(clipped != req))
        return ActuatorReport(clipped.copy(), was_clipped, False,
                              "clipped to the length stops" if was_clipped else None)

    def accepted(self) -> np.ndarray:
        return self._world.setpoint_m.copy()

    def poll(self) -> ActuatorReport:
        return ActuatorReport(self.accepted(), False, False, None)

    def measured(self) -> None:
        return None   # like a motor board without encoders: the loop sees only the camera

    def hold(self) -> ActuatorReport:
        """Hold where the tendons are now, not where the last setpoint would take them.
        Thread-safe (an out-of-band Stop calls it from another thread)."""
        with self._world.lock:
            self._world.advance_to(self._now())
            self._world.set_setpoint(self._world.motor_m.copy())
            return ActuatorReport(self.accepted(), False, False, "hold")

    def latch(self) -> None:
        self._stopped = True      # read under the world's lock by command(): no lock needed

    def stop(self, timeout_s: float | None = None) -> ActuatorReport:
        self.latch()              # before the lock: a command waiting for it sees the latch
        lock = self._world.lock
        if not lock.acquire(timeout=-1 if timeout_s is None else timeout_s):
            raise DeviceError("simulated actuator: busy, the hold was not applied")
        try:
            return self.hold()
        finally:
            lock.release()

    def recover(self, servos: list[int] | None = None) -> str:
        if not self._stopped:
            raise DeviceError("Recover only while the robot holds or has faulted: Stop first")
        return "nothing to recover: the simulated motors latch no hardware error"

    def resume(self) -> None:
        with self._world.lock:
            self._stopped = False

    def contradictions(self, estimated_m: np.ndarray) -> str | None:
        """None: the simulated motors know their lengths (no turn count to lose)."""
        return None

    def close(self) -> None:
        self.hold()
