"""Tendon actuator on Dynamixel X-series servos, one spool per tendon (Protocol 2.0).

connect: ping every id (a missing one refuses to start, naming it); extended-position mode,
written only where a servo is not in it already (the write resets the turn count); each
servo's reading taken to its turn (drivers.dynamixel.turns: the positions saved beside the
tendons file, a servo whose turn is unknown refused, naming it); torque off, the profile
velocity at the tendon speed limit, goals at the present positions, torque on; and only once
every servo is configured, the bus watchdog armed (the servos stop by themselves when this
program dies or hangs). Each command is one sync write of every goal position and one sync read
of the present positions (the measured lengths); the hardware error status and the watchdog
are read every error_poll_s (a watchdog that reads 0 is a servo that restarted: torque off, turn
count lost; a fault, and Start sets it up again); the multi-turn positions are saved twice a
second, and only while no reading has contradicted physics. Every failure raises DeviceError
naming the servo: the loop holds and faults. Goals never leave the length stops. close() holds
with torque on; `python -m app devices --release` turns the torque off."""

from __future__ import annotations

import contextlib
import threading
import time

import numpy as np

from drivers.dynamixel.bus import (
    GOAL_POSITION,
    PRESENT_POSITION,
    TORQUE_ENABLE,
    WATCHDOG_EXPIRED,
    DynamixelBus,
    HardwareAlert,
    NoReply,
)
from drivers.dynamixel.position_watch import PositionWatch
from drivers.dynamixel.recovery import Recovery
from drivers.dynamixel.servo_errors import RegisterPoll, read_latched_error
from drivers.dynamixel.servo_setup import (
    arm_watchdogs,
    check_within_stops,
    ensure_extended_position_mode,
    hold_where_they_are,
    watchdogs_reading,
)
from drivers.dynamixel.tendon_settings import (  # noqa: F401 - part of this module's API
    RETRY_SHARE,
    RPM_PER_PROFILE_UNIT,
    DynamixelTendonSettings,
    profile_velocity_for,
)
from drivers.dynamixel.turns import TurnsWriter, load_turns, resolve_turns, turns_contradicted
from drivers.interfaces import STOPPED, ActuatorReport, DeviceError, DeviceLifecycle

# At the tendon speed limit (20 mm/s on a 10 mm spool) a horn turns 650 ticks in 0.5 s: the
# saved position stays within the quarter turn (turns.MAX_DRIFT_TICKS) that a power cut at any
# moment can be unwrapped from.
SAVE_TURNS_EVERY_S = 0.5


class DynamixelTendonActuator(Recovery, DeviceLifecycle):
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
        self._registers = RegisterPoll(bus, self._flat, self._name, settings.error_poll_s,
                                       settings.watchdog_s, self._tendon_mm,
                                       self._distrust_turns)
        self._connected = False
        self._stopped = False           # a Stop latched: commands refused until resume()
        self._held: ActuatorReport | None = None   # the latched Stop's confirmed hold
        self.models: dict[int, int] = {}
        # Ticks each servo's own count is short by (whole turns lost to power or a mode write).
        self._turn_ticks = np.zeros(self._ids.shape, np.int64)
        self.turns: dict[int, str] = {}  # servo -> how its turn was known, for `devices`
        self._saved_s = -np.inf
        # Turns saved only from a setup until a jump or a restart: never write a wrong one down.
        self._turns_trusted = False
        self._writer = None if settings.turns_path is None else TurnsWriter(settings.turns_path)
        self.missed_replies = 0          # cycles whose read failed, for the status panel
        self.tripped: list[tuple] = []   # (when, servos) whose watchdog a Start cleared
        self.restarted: list[tuple] = []  # (when, servos) a Start set up again after a restart
        self._missed_in_a_row = 0
        self._velocity = (settings.profile_velocity if settings.profile_velocity is not None
                          else profile_velocity_for(settings.max_speed_mps,
                                                    settings.calibration.spool_radius_m))
        self._watch = PositionWatch(self._velocity * RPM_PER_PROFILE_UNIT)

    @property
    def sections(self) -> int:
        return self._ids.shape[0]

    def _name(self, servo: int) -> str:
        k, j = np.argwhere(self._ids == servo)[0]
        return f"servo {servo} (section {k + 1}, tendon {j + 1})"

    # ------------------------------------------------------------------ lifecycle

    def connect(self) -> None:
        with self._lock:
            if self._connected:
                return
            self.bus.open()
            for servo in self._flat:
                try:
                    self.models[servo] = self.bus.ping(servo)
                except HardwareAlert as alert:
                    raise read_latched_error(self.bus, alert.servo, self._name) from alert
                except DeviceError as exc:
                    raise DeviceError(f"{self._name(servo)} does not answer on "
                                      f"{self.bus.port_name}: check its id, power and cable "
                                      f"({exc})") from exc
            self._set_up()
            self._connected = True

    def _set_up(self) -> None:
        """Mode, turns, the stops checked, every servo holding where it is, the watchdogs armed
        (drivers.dynamixel.servo_setup); at connect, and at Start after a servo restarted."""
        s = self.settings
        ensure_extended_position_mode(self.bus, self._flat)
        saved = None if s.turns_path is None else load_turns(s.turns_path)
        self._turn_ticks[:], self.turns = resolve_turns(self._read_own(), self._ids, saved,
                                                        self._name)   # each reading's turn
        self._watch.reset()
        present = self._read_present()
        lengths = s.calibration.lengths(present)
        check_within_stops(lengths, self._ids, s.length_min_m, s.length_max_m,
                           2 * s.calibration.tolerance_m() + 1e-6, self._name)
        own = present - self._turn_ticks        # in each servo's own count
        hold_where_they_are(self.bus, dict(zip(self._flat, own.ravel().tolist(), strict=True)),
                            self._velocity)
        arm_watchdogs(self.bus, self._flat, s.watchdog_s)
        self._accepted = np.clip(lengths, s.length_min_m, s.length_max_m)
        self._measured = lengths
        self._turns_trusted = True
        self._save_turns(present, force=True)

    def _save_turns(self, present: np.ndarray, force: bool = False) -> None:
        """Hand the multi-turn positions to the writer (at most once a second), or write them
        at once (force: at connect and close, outside the loop)."""
        if self._writer is None or not self._turns_trusted:
            return
        now = self._monotonic()
        if not force and now - self._saved_s < SAVE_TURNS_EVERY_S:
            return
        self._saved_s = now
        positions = {int(i): int(v) for i, v in zip(self._flat, present.ravel(), strict=True)}
        if force:
            self._writer.write_now(positions)
        else:
            self._writer.submit(positions)

    def close(self) -> None:
        """Hold where the tendons are, torque on; the watchdog stops the servos from then on."""
        with self._lock:
            if not self._connected:
                self.bus.close()
                return
            try:
                self.hold()
                self._save_turns(self._read_present(), force=True)
            except DeviceError:
                pass   # the bus is gone: the servos' watchdog stops them
            finally:
                self._connected = False
                if self._writer is not None:
                    self._writer.close()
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

    def _read_own(self, tolerate_alert: bool = False) -> np.ndarray:
        """Present positions (N, 3) as the servos count them."""
        values = self.bus.sync_read(PRESENT_POSITION, self._flat, signed=True,
                                    tolerate_alert=tolerate_alert)
        return np.array([values[i] for i in self._flat], np.int64).reshape(self._ids.shape)

    def _read_present(self, tolerate_alert: bool = False) -> np.ndarray:
        """Present multi-turn positions (N, 3): the servos' counts with their lost turns."""
        return self._read_own(tolerate_alert) + self._turn_ticks

    def _write_goals(self, lengths_m: np.ndarray) -> np.ndarray:
        s = self.settings
        safe = np.clip(lengths_m, s.length_min_m, s.length_max_m)
        ticks = s.calibration.ticks(safe) - self._turn_ticks    # in each servo's own count
        self.bus.sync_write(GOAL_POSITION, dict(zip(self._flat, ticks.ravel().tolist(),
                                                    strict=True)))
        self._accepted = safe
        return safe

    def _measure(self) -> None:
        """Present positions every call; error status and watchdog when due. A cycle whose
        read gets no usable reply keeps the last measured lengths and is counted; the limit in
        a row is a fault, as are a hardware error and a position that moved faster than the
        servo can (a garbled reply, or a servo that lost its turn count to a power cut)."""
        try:
            self._measure_once()
        except NoReply as exc:
            self.missed_replies += 1
            self._missed_in_a_row += 1
            limit = self.settings.missed_replies_limit
            if self._missed_in_a_row >= limit:
                raise DeviceError(f"{exc} ({self._missed_in_a_row} cycles in a row, the limit "
                                  f"is {limit})") from exc
            return
        self._missed_in_a_row = 0

    def _measure_once(self) -> None:
        started = self._monotonic()            # the reading is taken after this
        try:
            present = self._read_present()
        except HardwareAlert as alert:
            raise read_latched_error(self.bus, alert.servo, self._name,
                                     self._tendon_mm(alert.servo)) from alert
        now = self._monotonic()
        self._check_motion(present, now, started)
        self._measured = self.settings.calibration.lengths(present)
        self._save_turns(present)
        self._registers.check(now)

    def _distrust_turns(self) -> None:
        self._turns_trusted = False

    def _tendon_mm(self, servo: int) -> tuple[float, float] | None:
        """(commanded, measured) length of servo's tendon in mm, when both are known."""
        accepted, measured = self._accepted, self._measured
        if accepted is None or measured is None:
            return None
        k, j = np.argwhere(self._ids == servo)[0]
        return float(accepted[k, j] * 1e3), float(measured[k, j] * 1e3)

    def _check_motion(self, present: np.ndarray, now: float, started: float) -> None:
        found = self._watch.check(present, now, started)
        if found is not None:
            (k, j), jump, dt = found
            self._turns_trusted = False
            raise DeviceError(
                f"{self._name(int(self._ids[k, j]))}: its position jumped {jump} ticks in "
                f"{dt * 1e3:.0f} ms, more than it can turn: a garbled reply, or a power cut that "
                "lost its turn count (reconnect: the saved turns restore it)")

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
            with self._cycle_deadline():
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
                started, ticks = self._monotonic(), self._read_present_retrying()
                # A reading that jumped is not held to: a garbled one would move the horn.
                self._check_motion(ticks, self._monotonic(), started)
                present = self.settings.calibration.lengths(ticks)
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
            self._save_turns(ticks)
            # A sync write gets no reply: say which servos ignored it (their watchdog expired).
            try:
                expired = watchdogs_reading(self.bus, self._flat, WATCHDOG_EXPIRED, True)
            except DeviceError:       # the positions are confirmed; the next poll reads it
                expired = []
            names = ", ".join(self._name(servo) for servo in expired)
            note = f"hold; {names}: watchdog expired, stopped by themselves" if names else "hold"
            return ActuatorReport(accepted.copy(), False, False, note, self.measured())

    def latch(self) -> None:
        """drivers.interfaces.TendonActuator.latch: a plain store, read by command() under the
        bus lock, so a command waiting for the lock is refused."""
        self._stopped = True

    def _read_present_retrying(self) -> np.ndarray:
        """The hold's read of the present positions (despite a hardware alert), tried again
        after a missed reply, as a command tolerates one: missed_replies_limit tries in all.
        Each miss is counted; the last one's NoReply is raised."""
        limit = max(1, self.settings.missed_replies_limit)
        for attempt in range(limit):
            try:
                ticks = self._read_present(tolerate_alert=True)
            except NoReply:
                self.missed_replies += 1
                if attempt == limit - 1:
                    raise
                continue
            self._missed_in_a_row = 0
            return ticks
        raise AssertionError("unreachable")

    def stop(self, timeout_s: float | None = None) -> ActuatorReport:
        """Hold and latch (drivers.interfaces.TendonActuator.stop). The latch is set before the
        bus lock is taken, so a cycle's command still waiting for the lock is refused. A Stop
        on a robot latched and held since (the loop's own after the operator's) writes nothing:
        no goal follows a confirmed hold until Start."""
        self.latch()
        if not self._lock.acquire(timeout=-1 if timeout_s is None else timeout_s):
            raise DeviceError(f"tendon servos on {self.bus.port_name}: the bus is busy (a "
                              f"transfer stuck for {timeout_s:g} s?): the hold is not "
                              "confirmed")
        try:
            if self._held is None:
                self._held = self.hold()
            return self._held
        finally:
            self._lock.release()

    def poll(self) -> ActuatorReport:
        """Read back without commanding (keeps the watchdog fed while the loop is idle)."""
        with self._lock:
            self._require_connected()
            with self._cycle_deadline():
                self._measure()
            return ActuatorReport(self.accepted(), False, False, None, self.measured())

    @contextlib.contextmanager
    def _cycle_deadline(self):
        """A cycle's transfers (not a hold's, nor a set-up's) retry only within the period."""
        period = self.settings.period_s
        self.bus.deadline_s = (None if period is None
                               else time.monotonic() + RETRY_SHARE * period)
        try:
            yield
        finally:
            self.bus.deadline_s = None

    def contradictions(self, estimated_m: np.ndarray) -> str | None:
        """drivers.interfaces.TendonActuator.contradictions: a tendon measured a whole spool
        turn from the camera's estimate is on the wrong turn (drivers.dynamixel.turns)."""
        measured = self.measured()
        return None if measured is None else turns_contradicted(
            measured, estimated_m, self._ids, self.settings.calibration.spool_radius_m,
            self._name)

    def accepted(self) -> np.ndarray:
        with self._lock:
            if self._accepted is None:
                return np.broadcast_to(self.settings.length_min_m, self._ids.shape).copy()
            return self._accepted.copy()

    def measured(self) -> np.ndarray | None:
        with self._lock:
            return None if self._measured is None else self._measured.copy()

    def health(self) -> dict:
        """For display, without the bus lock: the status must not freeze while a transfer is
        stuck. Every figure is a counter or an array that is replaced, never changed in place,
        so each reference read here is one consistent value (perhaps a cycle old)."""
        measured, accepted = self._measured, self._accepted
        out = {"bus": self.bus.port_name, "bus errors": self.bus.errors,
               "replies missed": self.missed_replies}
        writer_error = None if self._writer is None else self._writer.error
        if writer_error:
            out["turns file"] = writer_error
        if measured is not None and accepted is not None:
            out["tracking error (mm)"] = float(np.max(np.abs(measured - accepted)) * 1e3)
        return out
