"""Tendon actuator on Dynamixel X-series servos, one spool per tendon (Protocol 2.0).

connect: ping every id (a missing one refuses to start, naming it), extended-position mode with
torque off, the bus watchdog on (the servos stop by themselves when this program dies or
hangs), the profile velocity at the tendon speed limit, goals at the present positions, then
torque on. Each command is one sync write of every goal position and one sync read of the
present positions (the measured lengths); the hardware error status and the watchdog are read
every error_poll_s. Every failure raises DeviceError naming the servo: the loop holds and
faults. Goals never leave the length stops. close() holds with torque on; `python -m app devices
--release` turns the torque off.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from drivers.dynamixel.bus import (
    BUS_WATCHDOG,
    EXTENDED_POSITION_MODE,
    GOAL_POSITION,
    HARDWARE_ERROR_STATUS,
    OPERATING_MODE,
    PRESENT_POSITION,
    PROFILE_VELOCITY,
    TORQUE_ENABLE,
    WATCHDOG_EXPIRED,
    WATCHDOG_UNIT_S,
    DynamixelBus,
    HardwareAlert,
    describe_hardware_error,
)
from drivers.dynamixel.spool import SpoolCalibration
from drivers.interfaces import STOPPED, ActuatorReport, DeviceError, DeviceLifecycle

RPM_PER_PROFILE_UNIT = 0.229


@dataclass(frozen=True)
class DynamixelTendonSettings:
    ids: np.ndarray                 # (N, 3) servo ids, tendons at 90 / 210 / 330 deg
    calibration: SpoolCalibration
    length_min_m: float
    length_max_m: float
    max_speed_mps: float            # the tendon speed limit: the servos' profile velocity
    watchdog_s: float = 0.5
    error_poll_s: float = 0.25
    profile_velocity: int | None = None   # None: from max_speed_mps


def profile_velocity_for(speed_mps: float, spool_radius_m: float) -> int:
    """X-series profile velocity (0.229 rpm units, at least 1) for a tendon speed."""
    rpm = speed_mps / (2 * np.pi * spool_radius_m) * 60.0
    return max(1, int(np.floor(rpm / RPM_PER_PROFILE_UNIT)))


class DynamixelTendonActuator(DeviceLifecycle):
    """Implements drivers.interfaces.TendonActuator. Thread-safe: the bus lock serialises the
    loop's commands and an out-of-band hold."""

    def __init__(self, bus: DynamixelBus, settings: DynamixelTendonSettings,
                 monotonic=time.monotonic):
        self.bus = bus
        self.settings = settings
        self._ids = np.asarray(settings.ids, int)
        self._flat = [int(i) for i in self._ids.ravel()]
        self._monotonic = monotonic
        self._lock = threading.RLock()
        self._accepted: np.ndarray | None = None
        self._measured: np.ndarray | None = None
        self._last_poll_s = -np.inf
        self._connected = False
        self._stopped = False           # a Stop latched: commands refused until resume()
        self.models: dict[int, int] = {}

    @property
    def sections(self) -> int:
        return self._ids.shape[0]

    def _name(self, servo: int) -> str:
        k, j = np.argwhere(self._ids == servo)[0]
        return f"servo {servo} (section {k + 1}, tendon {j + 1})"

    # ------------------------------------------------------------------ lifecycle

    def connect(self) -> None:
        s = self.settings
        with self._lock:
            if self._connected:
                return
            self.bus.open()
            for servo in self._flat:
                try:
                    self.models[servo] = self.bus.ping(servo)
                except HardwareAlert as alert:
                    raise DeviceError(f"{self._hardware_error(alert)}: power-cycle or reboot "
                                      "the servo") from alert
                except DeviceError as exc:
                    raise DeviceError(f"{self._name(servo)} does not answer on "
                                      f"{self.bus.port_name}: check its id, power and cable "
                                      f"({exc})") from exc
            present = self._read_present()
            lengths = s.calibration.lengths(present)
            tol = 2 * s.calibration.tolerance_m() + 1e-6
            outside = np.argwhere((lengths < s.length_min_m - tol)
                                  | (lengths > s.length_max_m + tol))
            if len(outside):
                k, j = outside[0]
                raise DeviceError(
                    f"{self._name(int(self._ids[k, j]))} is at a tendon length of "
                    f"{lengths[k, j]:.4f} m, outside the stops [{s.length_min_m}, "
                    f"{s.length_max_m}] m: check the tendon calibration (calibrate tendons)")
            velocity = (s.profile_velocity if s.profile_velocity is not None else
                        profile_velocity_for(s.max_speed_mps, s.calibration.spool_radius_m))
            watchdog = max(1, int(round(s.watchdog_s / WATCHDOG_UNIT_S)))
            for servo, tick in zip(self._flat, present.ravel(), strict=True):
                self.bus.write(servo, TORQUE_ENABLE, 0)
                self.bus.write(servo, OPERATING_MODE, EXTENDED_POSITION_MODE)
                self.bus.write(servo, BUS_WATCHDOG, 0)          # clears an expired watchdog
                self.bus.write(servo, PROFILE_VELOCITY, velocity)
                self.bus.write(servo, GOAL_POSITION, int(tick))
                self.bus.write(servo, BUS_WATCHDOG, watchdog)
                self.bus.write(servo, TORQUE_ENABLE, 1)
            self._accepted = np.clip(lengths, s.length_min_m, s.length_max_m)
            self._measured = lengths
            self._connected = True

    def close(self) -> None:
        """Hold where the tendons are, torque on; the watchdog stops the servos from then on."""
        with self._lock:
            if not self._connected:
                self.bus.close()
                return
            try:
                self.hold()
            except DeviceError:
                pass   # the bus is gone: the servos' watchdog stops them
            finally:
                self._connected = False
                self.bus.close()

    def release(self) -> None:
        """Torque off on every servo: the tendons go slack."""
        with self._lock:
            self.bus.open()
            for servo in self._flat:
                self.bus.write(servo, TORQUE_ENABLE, 0)

    # ------------------------------------------------------------------ commands

    def _require_connected(self) -> None:
        if not self._connected:
            raise DeviceError(f"tendon servos on {self.bus.port_name}: not connected")

    def _read_present(self, tolerate_alert: bool = False) -> np.ndarray:
        values = self.bus.sync_read(PRESENT_POSITION, self._flat, signed=True,
                                    tolerate_alert=tolerate_alert)
        return np.array([values[i] for i in self._flat], np.int64).reshape(self._ids.shape)

    def _write_goals(self, lengths_m: np.ndarray) -> np.ndarray:
        s = self.settings
        safe = np.clip(lengths_m, s.length_min_m, s.length_max_m)
        ticks = s.calibration.ticks(safe)
        self.bus.sync_write(GOAL_POSITION, dict(zip(self._flat, ticks.ravel().tolist(),
                                                    strict=True)))
        self._accepted = safe
        return safe

    def _hardware_error(self, alert: HardwareAlert) -> DeviceError:
        """The alert with the servo's name and what its error status says."""
        try:
            status = self.bus.read(alert.servo, HARDWARE_ERROR_STATUS, tolerate_alert=True)
            what = describe_hardware_error(status)
        except DeviceError:
            what = "status unread"
        return DeviceError(f"{self._name(alert.servo)}: hardware error: {what}")

    def _measure(self) -> None:
        """Present positions every call; error status and watchdog when due."""
        try:
            self._measured = self.settings.calibration.lengths(self._read_present())
        except HardwareAlert as alert:
            raise self._hardware_error(alert) from alert
        now = self._monotonic()
        if now - self._last_poll_s >= self.settings.error_poll_s:
            self._last_poll_s = now
            errors = self.bus.sync_read(HARDWARE_ERROR_STATUS, self._flat)
            for servo, status in errors.items():
                if status:
                    raise DeviceError(f"{self._name(servo)}: hardware error: "
                                      f"{describe_hardware_error(status)}")
            for servo, value in self.bus.sync_read(BUS_WATCHDOG, self._flat).items():
                if value == WATCHDOG_EXPIRED:
                    raise DeviceError(f"{self._name(servo)}: bus watchdog expired (the host "
                                      f"was silent for more than {self.settings.watchdog_s:g} "
                                      "s): the servo stopped")

    def command(self, setpoint_m: np.ndarray) -> ActuatorReport:
        req = np.asarray(setpoint_m, float)
        with self._lock:
            self._require_connected()
            if self._stopped:
                return ActuatorReport(self.accepted(), False, False, STOPPED, self.measured(),
                                      held=True)
            if req.shape != self._ids.shape or not np.all(np.isfinite(req)):
                return ActuatorReport(self.accepted(), False, True,
                                      f"setpoint must be finite with shape {self._ids.shape}",
                                      self.measured())
            accepted = self._write_goals(req)
            self._measure()
            clipped = bool(np.any(accepted != req))
            return ActuatorReport(accepted.copy(), clipped, False,
                                  "clipped to the length stops" if clipped else None,
                                  self.measured())

    def hold(self) -> ActuatorReport:
        """Every goal set to the present position (read despite a hardware alert: the other
        servos must stop where they are). If the positions cannot be read, the goals still go
        to the last measured ones, and DeviceError says that the hold is not confirmed: where
        the tendons are is then unknown."""
        with self._lock:
            self._require_connected()
            try:
                present = self.settings.calibration.lengths(
                    self._read_present(tolerate_alert=True))
            except DeviceError as exc:
                if self._measured is not None:
                    try:
                        self._write_goals(self._measured)
                    except DeviceError:
                        pass
                raise DeviceError(f"hold not confirmed: the present positions are unread "
                                  f"({exc})") from exc
            self._measured = present
            accepted = self._write_goals(present)
            return ActuatorReport(accepted.copy(), False, False, "hold", self.measured())

    def stop(self, timeout_s: float | None = None) -> ActuatorReport:
        """Hold and latch (drivers.interfaces.TendonActuator.stop). The latch is set before the
        bus lock is taken, so a cycle's command still waiting for the lock is refused."""
        self._stopped = True
        if not self._lock.acquire(timeout=-1 if timeout_s is None else timeout_s):
            raise DeviceError(f"tendon servos on {self.bus.port_name}: the bus is busy (a "
                              f"transfer stuck for {timeout_s:g} s?): the hold is not "
                              "confirmed")
        try:
            return self.hold()
        finally:
            self._lock.release()

    def resume(self) -> None:
        with self._lock:
            self._stopped = False

    def poll(self) -> ActuatorReport:
        """Read back without commanding (keeps the watchdog fed while the loop is idle)."""
        with self._lock:
            self._require_connected()
            self._measure()
            return ActuatorReport(self.accepted(), False, False, None, self.measured())

    def accepted(self) -> np.ndarray:
        with self._lock:
            if self._accepted is None:
                return np.full(self._ids.shape, self.settings.length_min_m)
            return self._accepted.copy()

    def measured(self) -> np.ndarray | None:
        with self._lock:
            return None if self._measured is None else self._measured.copy()

    def health(self) -> dict:
        with self._lock:
            out = {"bus": self.bus.port_name, "bus errors": self.bus.errors}
            if self._measured is not None and self._accepted is not None:
                out["tracking error (mm)"] = float(
                    np.max(np.abs(self._measured - self._accepted)) * 1e3)
            return out
