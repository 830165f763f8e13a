"""The tendon actuator's way back to Start (drivers.dynamixel.actuator mixes it in): after a
Stop, a fault, a restart or a latched hardware error. Apart from the commands because it is a
job of its own: setting servos up again while the robot holds, with the Stop's latch kept
until the operator's Start.

- resume() (the operator's Start): servos that restarted (or a reading that contradicted
  physics) are set up again as at connect, their turns from the saved positions; a tripped bus
  watchdog is cleared.
- recover(): servos whose hardware error latched (overload at a tendon's stop, a jammed
  section, a supply that sagged) are rebooted and set up again the same way; the latch stays.
"""

from __future__ import annotations

import time

from drivers.dynamixel.bus import (
    BUS_WATCHDOG,
    HARDWARE_ERROR_STATUS,
    WATCHDOG_EXPIRED,
    describe_hardware_error,
)
from drivers.dynamixel.servo_setup import WATCHDOG_AFTER_RESTART, arm_watchdogs, watchdogs_reading
from drivers.interfaces import DeviceError


class Recovery:
    """resume() and recover() of DynamixelTendonActuator: they use its bus, lock, ids, names,
    set-up and hold."""

    def resume(self) -> None:
        """Accept commands again (the operator's Start). First, servos that restarted (or a
        reading that contradicted physics) are set up again as at connect, their turns from
        the saved positions (a turn that cannot be known is refused, naming the servo); a
        tripped bus watchdog is cleared: written 0, the goals set to the present positions,
        armed again."""
        with self._lock:
            if self._connected:
                restarted = watchdogs_reading(self.bus, self._flat, WATCHDOG_AFTER_RESTART)
                if restarted or not self._turns_trusted:
                    self.restarted.append((time.strftime("%H:%M:%S"), restarted))
                    self._set_up()
                self._clear_tripped_watchdogs()
            self._stopped, self._held = False, None

    def recover(self, servos: list[int] | None = None) -> str:
        """drivers.interfaces.TendonActuator.recover: reboot the servos whose hardware error
        latched (servos None: those whose Hardware Error Status is set now), then set every
        servo up as at connect: extended-position mode, the profile velocity, goals where the
        horns are, torque on, the watchdogs armed, and the turns from the saved positions (a
        reboot loses the turn count as a power cut does; a turn that cannot be known is
        refused, naming the servo). Only while stopped (the Stop's latch stays: Start is the
        operator's). What it did, in words; DeviceError when it could not."""
        with self._lock:
            self._require_connected()
            if not self._stopped:
                raise DeviceError("Recover only while the robot holds or has faulted: Stop "
                                  "first")
            if servos is None:
                status = self.bus.sync_read(HARDWARE_ERROR_STATUS, self._flat,
                                            tolerate_alert=True)
                servos = [servo for servo in self._flat if status[servo]]
                found = {servo: describe_hardware_error(status[servo]) for servo in servos}
            else:
                found = {int(servo): "asked" for servo in servos}
            if not servos:
                return "nothing to recover: no servo reports a hardware error"
            booted = {servo: self.bus.reboot(servo) for servo in servos}
            self._set_up()                      # turns from the saved positions
            self._missed_in_a_row = 0
            self._held = None                   # the goals moved to where the horns are
            self.restarted.append((time.strftime("%H:%M:%S"), list(servos)))
            return "; ".join(f"{self._name(servo)} rebooted ({found[servo]}; answered after "
                             f"{booted[servo]:.2f} s), turn {self.turns.get(servo, '?')}"
                             for servo in servos)

    def _clear_tripped_watchdogs(self) -> None:
        tripped = watchdogs_reading(self.bus, self._flat, WATCHDOG_EXPIRED)
        for servo in tripped:
            self.bus.write(servo, BUS_WATCHDOG, 0)       # goal writes are refused until then
        if tripped:
            self.tripped.append((time.strftime("%H:%M:%S"), tripped))
            self._watch.reset()
            self.hold()                                  # the goals where the horns stopped
            arm_watchdogs(self.bus, tripped, self.settings.watchdog_s)
