"""`python -m app devices reboot [IDS] --config CONFIG`: bring back servos whose hardware error
latched (an overload at a tendon's stop, a jammed section, an input-voltage sag): each is
rebooted (the Reboot instruction; its firmware restarts, the error cleared, its torque off and
its turn count lost), then the tendon servos are set up as the actuator's connect does (the
mode, limits and watchdog, the turns from the saved positions, every servo holding where it
is) and left holding with their torque on, as Recover in the app does. IDS: the servos to
reboot (default: every configured servo, the tendons' and the gripper's). Exit status 0 when
every servo came back, 1 when one did not (named), 2 for an invalid config.
"""

from __future__ import annotations

from app.config import Config, ConfigError, load_config
from app.control.clock import WallClock
from drivers.interfaces import DeviceError


def reboot(cfg: Config, ids: list[int], say=print) -> int:
    from app.config.robot_model import model_from_config
    from app.devices.factory import build_actuator, build_bus
    from app.devices.twin import make_twin
    from drivers.dynamixel.bus import HARDWARE_ERROR_STATUS, describe_hardware_error

    act_cfg = cfg.devices.actuator
    if act_cfg.type != "dynamixel":
        raise ConfigError(f"devices.actuator.type: {act_cfg.type!r} has no servos to reboot")
    tendons = [int(i) for row in act_cfg.ids for i in row]
    known = tendons + ([cfg.devices.gripper.id] if cfg.devices.gripper.type == "dynamixel"
                       else [])
    unknown = [i for i in ids if i not in known]
    if unknown:
        raise ConfigError(f"servo {', '.join(map(str, unknown))}: not in the configuration "
                          f"(its servos: {', '.join(map(str, known))})")
    ids = ids or known
    model = model_from_config(cfg)
    twin = make_twin(cfg, model, WallClock().now) if cfg.devices.is_twin else None
    try:
        bus = build_bus(cfg, twin)
        # The same bus for the reboots and the set-up: the actuator's connect finds it open,
        # and its close (a hold, torque on, the watchdog armed) closes it.
        actuator = build_actuator(cfg, bus)
        try:
            bus.open()
            for servo in ids:
                try:
                    status = bus.read(servo, HARDWARE_ERROR_STATUS, tolerate_alert=True)
                    was = describe_hardware_error(status) if status else "no error"
                    took = bus.reboot(servo)
                except DeviceError as exc:
                    say(f"servo {servo}: not rebooted: {exc}")
                    return 1
                say(f"servo {servo}: rebooted (it had: {was}); answered after {took:.2f} s")
            # The tendon servos set up as at connect: their turns from the saved positions.
            try:
                actuator.connect()
            except DeviceError as exc:
                say(f"not restored: {exc}")
                return 1
            for servo in tendons:
                say(f"servo {servo}: holding, turn {actuator.turns.get(servo, '?')}")
        finally:
            actuator.close()       # connected: a hold, torque on; else it closes the bus only
    finally:
        if twin is not None:
            twin.close()
    return 0


def run(args) -> int:
    return reboot(load_config(args.config), list(args.ids))
