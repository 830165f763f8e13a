"""`python -m app devices setup --port PORT --id NEW [--baudrate B] [--return-delay-us U]
[--direction 1|-1] [--dry-run]`: set up a new servo (drivers.dynamixel.servo_provisioning). It
is found at any id and any standard baud rate; servos already set up may stay on the bus. Exit
status 0 when the servo is set up (or, with --dry-run, when it was found), 1 when it was not
(why, and what was found), 2 for invalid arguments.
"""

from __future__ import annotations

import sys

from app.config import ConfigError
from drivers.interfaces import DeviceError


def run(args) -> int:
    from drivers.dynamixel.servo_provisioning import (
        BAUD_RATES,
        FIELD_NAMES,
        apply_plan,
        choose_new,
        find_servos,
        settings_plan,
    )

    if args.port is None or args.id is None:
        raise ConfigError("devices setup: --port and --id are needed")
    if args.baudrate not in BAUD_RATES.values():
        raise ConfigError(f"--baudrate {args.baudrate}: one of "
                          f"{', '.join(map(str, BAUD_RATES.values()))}")
    try:
        plan = settings_plan(args.id, args.baudrate, args.return_delay_us, args.direction)
    except DeviceError as exc:
        raise ConfigError(str(exc)) from exc
    print(f"looking for servos on {args.port} at every standard baud rate ...", flush=True)
    try:
        found = find_servos(args.port)
        for servo in found:
            print(f"  found {servo.describe()}")
        new = choose_new(found, args.id, args.baudrate)
    except DeviceError as exc:
        print(f"not set up: {exc}", file=sys.stderr)
        return 1
    if args.dry_run:
        print(f"would set up {new.describe()} (torque off first):")
        for field, value in plan:
            print(f"  {FIELD_NAMES[field]:<18} {value}")
        return 0
    print(f"setting up {new.describe()}:")
    try:
        apply_plan(args.port, new, plan)
    except DeviceError as exc:
        print(f"not set up: {exc}", file=sys.stderr)
        return 1
    print(f"set up: id {args.id} at {args.baudrate} baud, extended-position mode, direction "
          f"{args.direction:+d}, return delay {args.return_delay_us // 2 * 2} us")
    return 0
