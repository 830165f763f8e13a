"""The operator's Recover, applied by the control loop between cycles (its "recover" command):
servos whose hardware error latched are brought back (TendonActuator.recover: reboot, their
settings and turns restored), only while the robot is not running, and the camera checks the
turns again before the next Start."""

from __future__ import annotations

from app.control.cycle_record import Mode


def recover_servos(loop) -> None:
    """loop: the app.control.loop.ControlLoop whose actuator to recover; its mode and message
    say what came of it (FAULT, with the reason, when Recover failed)."""
    if loop.mode is Mode.RUNNING:
        loop.message = "Recover only while the robot holds or has faulted: Stop first"
        return
    loop.actuator.latch()                   # not running: nothing moves until Start
    loop.slow_operation = "Recover"         # reboots take ~0.3 s a servo (the watchdog)
    try:
        done = loop.actuator.recover()
    except Exception as exc:  # noqa: BLE001 - the robot holds; say why
        loop.fault(f"Recover failed: {type(exc).__name__}: {exc}")
        return
    finally:
        loop.slow_operation = None
    if done.startswith("nothing to recover"):       # the mode and its reason stand
        loop.message = f"{loop.message}; {done}" if loop.message else done[0].upper() + done[1:]
        return
    loop.turn_check.again()
    loop.mode = Mode.HOLDING if loop.mode is Mode.FAULT else loop.mode
    loop.message = f"Recovered: {done}; Start when ready (the camera checks the turns first)"
