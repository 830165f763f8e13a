"""Setting up a new servo on the bus (`python -m app devices setup`), one at a time, as every
lab must before a first run: servos come from the factory at id 1, 57600 baud, a 500 us return
delay and position mode.

find_servos: a broadcast ping at every standard baud rate lists what answers (id, model).
choose_new: the servo to set up is the one found at a baud rate other than the asked one, else
the one at the factory id 1; when that is ambiguous (several candidates), nothing is chosen and
the caller lists what it found. A servo already set up may stay on the bus: only the chosen
one is written. An asked id that another servo already has is refused, naming it.

The plan (settings_plan) is written with the torque off, each value read back (the id and the
baud rate last, with no status awaited: the servo answers from its new id, at its new rate,
and is then found there and read back). In the order of the e-Manual's EEPROM table:
operating mode 4 (extended position), drive mode (direction), shutdown bits, temperature,
voltage and velocity limits, return delay, id, baud rate.

Written here, not taken from lerobot's `setup-motors` or the vendor's desktop tool: they set
ids and baud rates only, and both need their own stack; this is the project's bus (the same
SDK), with the settings the tendon driver depends on.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from drivers.dynamixel.bus import (
    MODEL_NAMES,
    OPERATING_MODE,
    TORQUE_ENABLE,
    DynamixelBus,
    to_bytes,
)
from drivers.interfaces import DeviceError

ID = (7, 1)
BAUD_RATE = (8, 1)
RETURN_DELAY_TIME = (9, 1)          # units of 2 us
DRIVE_MODE = (10, 1)                # bit 0: reverse direction
TEMPERATURE_LIMIT = (31, 1)         # deg C
MAX_VOLTAGE_LIMIT = (32, 2)         # units of 0.1 V
MIN_VOLTAGE_LIMIT = (34, 2)
VELOCITY_LIMIT = (44, 4)            # units of 0.229 rpm
SHUTDOWN = (63, 1)
# Baud Rate (8): value -> bits per second (the e-Manual). 4.5 Mbps is left out of the scan: the
# Linux serial line has no termios constant for it.
BAUD_RATES = {0: 9600, 1: 57600, 2: 115200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000,
              6: 4_000_000}
# The scan's order: the factory's rate first, then the project's.
SCAN_ORDER = (57600, 1_000_000, 115200, 2_000_000, 3_000_000, 4_000_000, 9600)
FACTORY_ID = 1
WRITE_SETTLE_S = 0.05              # an EEPROM write without a status packet, taken by then
EXTENDED_POSITION = 4
# Overheating, electrical shock, overload (the factory's bits): the servo drops its torque
# and latches; input voltage is left out, so a brief sag of the supply does not latch it.
SHUTDOWN_BITS = 0x34
# XM430-W350's own limits, written so that a servo set up once by another tool gets them back.
LIMITS = {TEMPERATURE_LIMIT: 80, MAX_VOLTAGE_LIMIT: 160, MIN_VOLTAGE_LIMIT: 95,
          VELOCITY_LIMIT: 200}
FIELD_NAMES = {OPERATING_MODE: "operating mode", DRIVE_MODE: "drive mode",
               SHUTDOWN: "shutdown", TEMPERATURE_LIMIT: "temperature limit",
               MAX_VOLTAGE_LIMIT: "max voltage limit", MIN_VOLTAGE_LIMIT: "min voltage limit",
               VELOCITY_LIMIT: "velocity limit", RETURN_DELAY_TIME: "return delay time",
               ID: "id", BAUD_RATE: "baud rate"}


@dataclass(frozen=True)
class Found:
    servo_id: int
    baudrate: int
    model: int

    def describe(self) -> str:
        return (f"id {self.servo_id} at {self.baudrate} baud "
                f"({MODEL_NAMES.get(self.model, f'model {self.model}')})")


def baud_code(bps: int) -> int:
    for code, rate in BAUD_RATES.items():
        if rate == bps:
            return code
    raise DeviceError(f"baud rate {bps}: not one the servos take "
                      f"({', '.join(map(str, BAUD_RATES.values()))})")


def find_servos(port: str, rates=SCAN_ORDER, latency_timer_ms: float | None = None
                ) -> list[Found]:
    """Every servo that answers a broadcast ping, at each rate in turn."""
    found = []
    for bps in rates:
        bus = DynamixelBus(port, bps, latency_timer_ms)
        bus.open()
        try:
            answers, _ = bus.raw(lambda port_, ph: ph.broadcastPing(port_))
        finally:
            bus.close()
        found += [Found(int(i), bps, int(v[0])) for i, v in sorted(answers.items())]
    return found


def choose_new(found: list[Found], new_id: int, baudrate: int) -> Found:
    """The servo to set up (module docstring); DeviceError naming what was found when none, or
    more than one, could be it, or when another servo already has new_id."""
    if not found:
        raise DeviceError("no servo answers at any baud rate: check its power and cable")
    listing = "; ".join(f.describe() for f in found)
    elsewhere = [f for f in found if f.baudrate != baudrate]
    candidates = elsewhere or [f for f in found if f.servo_id == FACTORY_ID]
    if len(candidates) != 1:
        raise DeviceError(f"cannot tell which servo is the new one (found: {listing}): connect "
                          "the new servo alone, or with servos already set up at "
                          f"{baudrate} baud")
    new = candidates[0]
    taken = [f for f in found if f.servo_id == new_id and f != new]
    if taken:
        raise DeviceError(f"id {new_id} is already on the bus ({taken[0].describe()}): choose "
                          "another id")
    return new


def settings_plan(new_id: int, baudrate: int, return_delay_us: int, direction: int
                  ) -> list[tuple[tuple[int, int], int]]:
    """(field, value) in the order they are written."""
    if not 0 <= new_id <= 252:
        raise DeviceError(f"--id {new_id}: a servo id is 0-252")
    if direction not in (1, -1):
        raise DeviceError(f"--direction {direction}: 1 or -1")
    if not 0 <= return_delay_us <= 508:
        raise DeviceError(f"--return-delay-us {return_delay_us}: 0-508 us (2 us units)")
    return [(OPERATING_MODE, EXTENDED_POSITION), (DRIVE_MODE, 1 if direction < 0 else 0),
            (SHUTDOWN, SHUTDOWN_BITS), *LIMITS.items(),
            (RETURN_DELAY_TIME, return_delay_us // 2), (ID, new_id),
            (BAUD_RATE, baud_code(baudrate))]


def apply_plan(port: str, servo: Found, plan, latency_timer_ms: float | None = None,
               say=print) -> None:
    """Write the plan to servo with its torque off, each value read back; the id and the baud
    rate last, with no status awaited, then the servo found at its new id and rate and both
    read back. DeviceError naming the field that did not take."""
    fields = dict(plan)
    new_id, bps = fields[ID], BAUD_RATES[fields[BAUD_RATE]]
    bus = DynamixelBus(port, servo.baudrate, latency_timer_ms)
    bus.open()
    try:
        bus.write(servo.servo_id, TORQUE_ENABLE, 0, tolerate_alert=True)
        for field, value in plan:
            if field in (ID, BAUD_RATE):
                continue
            bus.write(servo.servo_id, field, value, tolerate_alert=True)
            _verify(bus, servo.servo_id, field, value, say)
        for field in (ID, BAUD_RATE):
            at = new_id if field == BAUD_RATE else servo.servo_id
            bus.raw(lambda port_, ph, at=at, field=field: ph.writeTxOnly(
                port_, at, field[0], field[1], to_bytes(fields[field], field[1])))
            # No status is awaited: give the packet its wire time and the servo its EEPROM
            # write before the next packet, or before the line is closed and reopened.
            time.sleep(bus.wire_s(16) + WRITE_SETTLE_S)
            say(f"  {FIELD_NAMES[field]:<18} {fields[field]} (written)")
    finally:
        bus.close()
    bus = DynamixelBus(port, bps, latency_timer_ms)
    bus.open()
    try:
        try:
            bus.ping(new_id)
        except DeviceError as exc:
            raise DeviceError(f"the servo does not answer at id {new_id}, {bps} baud after its "
                              f"setup ({exc})") from exc
        for field in (ID, BAUD_RATE):
            _verify(bus, new_id, field, fields[field], say)
    finally:
        bus.close()


def _verify(bus: DynamixelBus, servo: int, field, value: int, say) -> None:
    got = bus.read(servo, field, tolerate_alert=True)
    if got != value:
        raise DeviceError(f"servo {servo}: {FIELD_NAMES[field]} reads {got} after writing "
                          f"{value}")
    say(f"  {FIELD_NAMES[field]:<18} {value} (read back)")
