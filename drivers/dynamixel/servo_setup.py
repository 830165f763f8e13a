"""Setting up tendon servos on the bus (drivers.dynamixel.actuator's connect, and its Start after
a servo restarted): the order of the writes is what keeps the robot safe.

- The operating mode is written only where a servo is not in extended-position mode already:
  the write resets its turn count (the e-Manual, XM430-W350).
- Each servo is configured with its torque off (its EEPROM and the expired watchdog writable),
  its goal at where its horn is, then its torque on: it holds, it does not jump.
- The bus watchdog is armed only once every servo is configured: while the last were set up
  (about 110 ms a servo at 57600 baud behind a 16 ms latency timer), the first would have heard
  nothing for longer than the watchdog.
"""

from __future__ import annotations

import time

import numpy as np

from drivers.dynamixel.bus import (
    BUS_WATCHDOG,
    EXTENDED_POSITION_MODE,
    GOAL_POSITION,
    OPERATING_MODE,
    PROFILE_VELOCITY,
    TORQUE_ENABLE,
    WATCHDOG_UNIT_S,
    DynamixelBus,
)
from drivers.interfaces import DeviceError

# What Bus Watchdog (98) reads after a power-on or a reboot: RAM at its default, the watchdog
# off. This driver always arms it, so 0 on a connected servo means the servo restarted: its
# torque is off and its turn count lost.
WATCHDOG_AFTER_RESTART = 0


def ensure_extended_position_mode(bus: DynamixelBus, servos: list[int]) -> None:
    for servo in servos:
        if bus.read(servo, OPERATING_MODE) != EXTENDED_POSITION_MODE:
            bus.write(servo, TORQUE_ENABLE, 0)
            bus.write(servo, OPERATING_MODE, EXTENDED_POSITION_MODE)


def check_within_stops(lengths_m: np.ndarray, ids: np.ndarray, length_min_m, length_max_m,
                       tolerance_m: float, name_of) -> None:
    """A tendon outside the length stops (one number, or (N, T) one a tendon) at connect: the
    calibration (or a turn) is wrong."""
    low = np.broadcast_to(length_min_m, np.shape(lengths_m))
    high = np.broadcast_to(length_max_m, np.shape(lengths_m))
    outside = np.argwhere((lengths_m < low - tolerance_m) | (lengths_m > high + tolerance_m))
    if len(outside):
        k, j = outside[0]
        raise DeviceError(
            f"{name_of(int(ids[k, j]))} is at a tendon length of {lengths_m[k, j]:.4f} m, "
            f"outside the stops [{low[k, j]:g}, {high[k, j]:g}] m: check the tendon "
            "calibration (calibrate tendons)")


def hold_where_they_are(bus: DynamixelBus, own_ticks: dict[int, int], velocity: int) -> None:
    """Torque off, watchdog cleared, profile velocity, goal = own_ticks (each servo's own count),
    torque on."""
    for servo, tick in own_ticks.items():
        bus.write(servo, TORQUE_ENABLE, 0)
        bus.write(servo, BUS_WATCHDOG, 0)          # clears an expired watchdog
        bus.write(servo, PROFILE_VELOCITY, velocity)
        bus.write(servo, GOAL_POSITION, int(tick))
        bus.write(servo, TORQUE_ENABLE, 1)


def arm_watchdogs(bus: DynamixelBus, servos: list[int], watchdog_s: float) -> None:
    value = watchdog_value(watchdog_s)
    for servo in servos:
        bus.write(servo, BUS_WATCHDOG, value)


def watchdog_value(watchdog_s: float) -> int:
    return max(1, int(round(watchdog_s / WATCHDOG_UNIT_S)))


def watchdogs_reading(bus: DynamixelBus, servos: list[int], value: int,
                      tolerate_alert: bool = False) -> list[int]:
    """The servos whose Bus Watchdog reads `value` (WATCHDOG_AFTER_RESTART, or the bus's
    WATCHDOG_EXPIRED: the watchdog tripped)."""
    return [servo for servo, v in bus.sync_read(BUS_WATCHDOG, servos,
                                                tolerate_alert=tolerate_alert).items()
            if v == value]


def expired_error(names: str, watchdog_s: float) -> DeviceError:
    return DeviceError(f"{names}: bus watchdog expired at {time.strftime('%H:%M:%S')} (the host "
                       f"was silent for more than {watchdog_s:g} s): the servos stopped; Start "
                       "clears it")


def restarted_error(names: str) -> DeviceError:
    return DeviceError(f"{names}: restarted at {time.strftime('%H:%M:%S')} (lost power, or "
                       "rebooted): torque off and the turn count lost, so the robot may "
                       "sag; Start sets it up again from the saved turns")
