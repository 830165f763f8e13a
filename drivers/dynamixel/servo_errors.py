"""The servos' errors, in words, and the registers that report them between commands.

A hardware error latches (the e-Manual, XM430-W350: Hardware Error Status, Shutdown): the servo
turns its torque off and refuses torque until it is rebooted. A tendon-driven robot meets it
when a tendon is driven against its stop or a section jams (overload), or when the supply sags
(input voltage). So the fault names the servo and the error bits, says what was commanded and
measured on that tendon (a tendon at its stop, or a section jammed, can then be seen), and how
to come back: Recover in the app or `python -m app devices reboot ID`
(DynamixelTendonActuator.recover: reboot, the mode, limits and watchdog restored, the turn from
the saved turns, then the camera's check of the turns before Start).
"""

from __future__ import annotations

from drivers.dynamixel.bus import (
    BUS_WATCHDOG,
    HARDWARE_ERROR_STATUS,
    WATCHDOG_EXPIRED,
    DynamixelBus,
    describe_hardware_error,
)
from drivers.dynamixel.servo_setup import (
    WATCHDOG_AFTER_RESTART,
    expired_error,
    restarted_error,
    watchdogs_reading,
)
from drivers.interfaces import DeviceError, LatchedFault


class LatchedError(LatchedFault):
    """A servo's hardware error: it holds no torque until rebooted (`servo`, `status` bits)."""

    def __init__(self, message: str, servo: int, status: int | None):
        super().__init__(message)
        self.servo, self.status = servo, status


def latched_error(servo: int, status: int | None, name_of,
                  tendon_mm: tuple[float, float] | None = None) -> LatchedError:
    """The fault for servo's hardware error status (None: unread), with its tendon's commanded
    and measured lengths (mm) when known."""
    what = "status unread" if status is None else describe_hardware_error(status)
    tendon = ""
    if tendon_mm is not None:
        commanded, measured = tendon_mm
        tendon = (f"; its tendon was commanded {commanded:.1f} mm and measured {measured:.1f} "
                  f"mm ({measured - commanded:+.1f} mm: a tendon at its stop or a section "
                  "jammed?)")
    return LatchedError(
        f"{name_of(servo)}: hardware error: {what} (latched: the servo turned its torque off "
        f"and takes none until it is rebooted){tendon}; clear the cause, then Recover in the "
        f"app or `python -m app devices reboot {servo}`", servo, status)


def read_latched_error(bus: DynamixelBus, servo: int, name_of,
                       tendon_mm: tuple[float, float] | None = None) -> LatchedError:
    """latched_error with the servo's Hardware Error Status read from it (a servo that flagged
    the alert bit)."""
    try:
        status = bus.read(servo, HARDWARE_ERROR_STATUS, tolerate_alert=True)
    except DeviceError:
        status = None
    return latched_error(servo, status, name_of, tendon_mm)


class RegisterPoll:
    """Between commands, one register a cycle when due (every poll_s): the hardware error status,
    then the bus watchdogs the next. On a slow bus (57600 baud behind a 16 ms latency timer)
    both in one cycle overran its period."""

    def __init__(self, bus: DynamixelBus, servos: list[int], name_of, poll_s: float,
                 watchdog_s: float, tendon_mm, on_restart):
        """tendon_mm(servo): its tendon's commanded and measured mm (or None), for a latched
        error's message; on_restart(): called before a restart is raised (the turn count is
        lost)."""
        self.bus, self.servos, self.name_of = bus, servos, name_of
        self.poll_s, self.watchdog_s = poll_s, watchdog_s
        self.tendon_mm, self.on_restart = tendon_mm, on_restart
        self._last_s = float("-inf")
        self._watchdogs_next = True

    def check(self, now_s: float) -> None:
        """Raise the error the due register shows: LatchedError, a restart or an expired
        watchdog; nothing when none is due."""
        if now_s - self._last_s < self.poll_s:
            return
        self._watchdogs_next = not self._watchdogs_next
        if not self._watchdogs_next:
            errors = self.bus.sync_read(HARDWARE_ERROR_STATUS, self.servos, tolerate_alert=True)
            for servo, status in errors.items():
                if status:
                    raise latched_error(servo, status, self.name_of, self.tendon_mm(servo))
            return
        self._last_s = now_s
        watchdogs = self.bus.sync_read(BUS_WATCHDOG, self.servos)
        restarted = ([] if WATCHDOG_AFTER_RESTART not in watchdogs.values() else
                     watchdogs_reading(self.bus, self.servos, WATCHDOG_AFTER_RESTART))
        if restarted:                                       # seen twice: not a late reply
            self.on_restart()
            raise restarted_error(", ".join(self.name_of(servo) for servo in restarted))
        expired = [servo for servo, value in watchdogs.items() if value == WATCHDOG_EXPIRED]
        if expired:
            raise expired_error(", ".join(self.name_of(servo) for servo in expired),
                                self.watchdog_s)
