"""`python -m app devices [--config F] [--json] [--release]`: what is connected, and whether the
configured devices answer.

Lists the RealSense cameras and the serial ports found, then checks each configured device:
the camera (its serial among those found, or the recording plays), every tendon servo and the
gripper servo (id, model number, firmware, present position, hardware error). Exit status 0
when every configured device answers, 1 when one does not (named), 2 for an invalid config.
--release turns the torque of every configured servo off (the tendons go slack).
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from app.config import Config, ConfigError, load_config
from app.control.clock import WallClock
from drivers.interfaces import DeviceError


def serial_ports() -> list[dict]:
    from serial.tools import list_ports

    return [{"device": p.device, "description": p.description, "serial": p.serial_number or ""}
            for p in list_ports.comports()]


def realsense_devices() -> tuple[list[dict], str | None]:
    try:
        from drivers.realsense import list_devices

        return list_devices(), None
    except DeviceError as exc:
        return [], str(exc)


def check_camera(cfg: Config, found: list[dict]) -> dict:
    cam = cfg.devices.camera
    out = {"type": cam.type}
    if cam.type == "sim":
        out["ok"] = True
        return out
    if cam.type == "realsense":
        serials = [d["serial"] for d in found]
        if cam.serial:
            out["ok"] = cam.serial in serials
            out["problem"] = None if out["ok"] else f"RealSense {cam.serial} not found"
        else:
            out["ok"] = len(found) == 1
            out["problem"] = (None if out["ok"] else
                              f"{len(found)} RealSense cameras found: set devices.camera.serial "
                              "to one" if found else "no RealSense camera found")
        return out
    from drivers.realsense import RealSenseCamera

    camera = RealSenseCamera(WallClock().now, replay_path=cam.path)
    out["path"] = cam.path
    try:
        camera.connect()
        intr = camera.intrinsics
        out.update(ok=True, width=intr.width, height=intr.height, fx=intr.fx, fy=intr.fy)
    except DeviceError as exc:
        out.update(ok=False, problem=str(exc))
    finally:
        camera.close()
    return out


class TendonLengths:
    """Each tendon servo's length (mm) from its reading, with the turn its spool is on
    (drivers.dynamixel.turns): resolved from the saved positions, or unknown."""

    def __init__(self, cfg: Config):
        from app.devices.factory import load_tendon_calibration
        from drivers.dynamixel.turns import load_turns, turns_path

        try:
            self.calibration = load_tendon_calibration(cfg)
            self.problem = None
        except ConfigError as exc:
            self.calibration, self.problem = None, str(exc)
        try:
            self.saved, self.turns_problem = load_turns(
                turns_path(cfg.devices.actuator.calibration)), None
        except DeviceError as exc:           # a damaged file: every turn unknown, and why
            self.saved, self.turns_problem = None, str(exc)

    def of(self, servo: int, tendon: tuple[int, int], reading: int) -> dict:
        from drivers.dynamixel.turns import unwrap

        if self.calibration is None:
            return {"length_mm": None, "turn": f"not known: no tendon calibration ({self.problem})"}
        if self.turns_problem is not None:
            return {"length_mm": None, "turn": f"unknown: {self.turns_problem}"}
        if self.saved is None or servo not in self.saved:
            position, turn = reading, "not checked (no saved turn: taken as read)"
        else:
            found = unwrap(reading, self.saved[servo])
            if not found.known:
                return {"length_mm": None,
                        "turn": f"unknown ({found.drift_ticks} ticks from the saved turn: "
                                "run `python -m app calibrate tendons`)"}
            position, turn = found.position, found.describe()
        ticks = np.full(self.calibration.zero_ticks.shape, position)
        length = self.calibration.lengths(ticks)[tendon]
        return {"length_mm": round(float(length) * 1e3, 2), "turn": turn}


def check_servos(cfg: Config, release: bool) -> tuple[list[dict], str | None, str | None]:
    """Every configured servo as a row; the first problem in words, or None; what to do about
    the USB adapter's latency timer, or None."""
    act, grip = cfg.devices.actuator, cfg.devices.gripper
    if act.type != "dynamixel":
        return [], None, None
    from app.config.robot_model import model_from_config
    from app.devices.factory import open_servo_bus
    from drivers.dynamixel.bus import (
        FIRMWARE_VERSION,
        HARDWARE_ERROR_STATUS,
        MODEL_NAMES,
        MODEL_NUMBER,
        PRESENT_POSITION,
        TORQUE_ENABLE,
        HardwareAlert,
        describe_hardware_error,
    )

    servos = [(i, f"section {k + 1}, tendon {j + 1}") for k, row in enumerate(act.ids)
              for j, i in enumerate(row)]
    tendon_of = {i: (k, j) for k, row in enumerate(act.ids) for j, i in enumerate(row)}
    lengths = TendonLengths(cfg)
    if grip.type == "dynamixel":
        servos.append((grip.id, "gripper"))
    rows, problem = [], None
    with open_servo_bus(cfg, model_from_config(cfg), WallClock().now) as bus:
        latency = None if cfg.devices.is_twin else bus.latency_warning()
        for servo, role in servos:
            row = {"id": servo, "role": role}
            try:
                t0 = time.perf_counter()
                row["model_number"] = bus.ping(servo)
                # A ping's round trip: the wire, its return delay, the adapter's latency timer.
                row["round_trip_ms"] = (time.perf_counter() - t0) * 1e3
            except HardwareAlert:
                row["model_number"] = bus.read(servo, MODEL_NUMBER, tolerate_alert=True)
            except DeviceError as exc:
                row["answers"] = False
                problem = problem or f"servo {servo} ({role}) does not answer: {exc}"
                rows.append(row)
                continue
            row["answers"] = True
            row["model"] = MODEL_NAMES.get(row.get("model_number"), "unknown")
            row["firmware"] = bus.read(servo, FIRMWARE_VERSION, tolerate_alert=True)
            row["present_position"] = bus.read(servo, PRESENT_POSITION, signed=True,
                                               tolerate_alert=True)
            if servo in tendon_of:
                row.update(lengths.of(servo, tendon_of[servo], row["present_position"]))
                if "from the saved turn" in row.get("turn", ""):   # the actuator refuses it
                    problem = problem or f"servo {servo} ({role}): its turn is {row['turn']}"
            status = bus.read(servo, HARDWARE_ERROR_STATUS, tolerate_alert=True)
            row["hardware_error"] = describe_hardware_error(status) if status else None
            if status:
                problem = problem or (f"servo {servo} ({role}) hardware error: "
                                      f"{row['hardware_error']}")
            if release:
                bus.write(servo, TORQUE_ENABLE, 0, tolerate_alert=True)
                row["torque"] = "off"
            rows.append(row)
    return rows, problem, latency


def run(args) -> int:
    cfg = load_config(args.config)
    found, rs_problem = realsense_devices()
    report = {"realsense": found, "serial_ports": serial_ports()}
    if rs_problem:
        report["realsense_problem"] = rs_problem
    problems = []
    report["camera"] = check_camera(cfg, found)
    if not report["camera"]["ok"]:
        problems.append(f"camera: {report['camera']['problem']}")
    try:
        report["servos"], problem, latency = check_servos(cfg, args.release)
        if problem:
            problems.append(problem)
        if latency:
            report["latency_timer"] = latency
    except DeviceError as exc:
        report["servos"] = []
        problems.append(str(exc))
    report["ok"] = not problems
    report["problems"] = problems
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        _print_text(cfg, report)
    return 0 if not problems else 1


def _print_text(cfg: Config, report: dict) -> None:
    print("RealSense cameras: " + (", ".join(f"{d['name']} {d['serial']} (firmware "
                                             f"{d['firmware']})" for d in report["realsense"])
                                   or report.get("realsense_problem", "none found")))
    print("serial ports: " + (", ".join(f"{p['device']} ({p['description']})"
                                        for p in report["serial_ports"]) or "none found"))
    cam = report["camera"]
    print(f"configured camera: {cam['type']}: {'answers' if cam['ok'] else cam['problem']}")
    act = cfg.devices.actuator
    if act.type == "dynamixel":
        print(f"servos on {act.port} at {act.baudrate} baud:")
        for row in report["servos"]:
            if not row["answers"]:
                print(f"  id {row['id']:3d} ({row['role']}): does not answer")
                continue
            print(f"  id {row['id']:3d} ({row['role']}): {row['model']} (model "
                  f"{row['model_number']}), firmware {row['firmware']}, present position "
                  f"{row['present_position']}"
                  + (f", tendon {row['length_mm']:.1f} mm" if row.get("length_mm") is not None
                     else "")
                  + (f", turn {row['turn']}" if "turn" in row else "")
                  + f", hardware error: {row['hardware_error'] or 'none'}"
                  + (f", round trip {row['round_trip_ms']:.1f} ms"
                     if "round_trip_ms" in row else "")
                  + (", torque off" if row.get("torque") == "off" else ""))
    else:
        print(f"configured actuator: {act.type}")
    if report.get("latency_timer"):
        print(f"note: {report['latency_timer']}")
    for problem in report["problems"]:
        print(f"problem: {problem}", file=sys.stderr)
