"""The one device seam: camera, tendon actuator and gripper built from the configuration, for
every entry point (the app, `experiment`, `task`, `calibrate`, `devices`).

SDKs are imported only for the devices configured. open_devices connects them all (closing
the ones already open when a later one fails) and checks that the camera reports the
configured intrinsics; DeviceSet.close() closes them all, whatever fails.
"""

from __future__ import annotations

import contextlib
import dataclasses
import sys
from dataclasses import dataclass

import numpy as np

from app.config import Config, ConfigError
from app.config.robot_model import model_from_config, motor_stops_m
from app.devices.deadline_camera import DeadlineCamera
from app.devices.sim import SimDevices, make_sim_devices
from app.devices.tendon_calibration import (  # noqa: F401 - the seam names it
    TendonCalibrationFile,
    load_tendon_calibration,
)
from app.devices.twin import TwinWorld, make_twin
from core.camera_model import Intrinsics
from core.robot_model import RobotModel
from drivers.interfaces import Camera, DeviceError, Gripper, TendonActuator

INTRINSICS_TOLERANCE_PX = 0.5


@dataclass
class DeviceSet:
    camera: Camera
    actuator: TendonActuator
    gripper: Gripper | None
    sim: SimDevices | None = None     # the simulated world and renderer, when simulated
    twin: TwinWorld | None = None     # the digital twin's bench, which drives `sim`

    @property
    def simulated(self) -> bool:
        """A simulated world is rendered (fully simulated, or the twin)."""
        return self.sim is not None

    @property
    def world_step(self):
        """What the scheduler advances before each cycle (app.control.thread): the simulated
        world (on the twin: after its motors are set to the bench's horns), or None on
        hardware."""
        if self.twin is not None:
            return self.twin.step_world
        return None if self.sim is None else self.sim.step_world

    def health(self) -> dict:
        out = {}
        for device in (self.camera, self.actuator, self.gripper):
            if device is not None:
                try:
                    out.update(device.health())
                except Exception as exc:  # noqa: BLE001 - health is for display only
                    out[type(device).__name__] = f"health unavailable: {exc}"
        return out

    def close(self) -> list[str]:
        """Close every device (gripper, actuator, camera); returns what failed, in words."""
        failures = []
        for device in (self.gripper, self.actuator, self.camera):
            if device is None:
                continue
            try:
                device.close()
            except Exception as exc:  # noqa: BLE001 - the others must still close
                failures.append(f"{type(device).__name__}: {exc}")
        if self.twin is not None:
            try:
                self.twin.close()     # after the actuator's last hold: the bench keeps it
            except Exception as exc:  # noqa: BLE001 - reported like a device's
                failures.append(f"twin bench: {exc}")
        return failures

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def build_camera(cfg: Config, now) -> Camera:
    cam = cfg.devices.camera
    from drivers.realsense import RealSenseCamera

    return RealSenseCamera(now, width=cfg.camera.width, height=cfg.camera.height, fps=cam.fps,
                           serial=cam.serial,
                           replay_path=cam.path if cam.type == "replay" else None,
                           repeat=cam.repeat)


def build_bus(cfg: Config, twin: TwinWorld | None = None):
    """On the twin the bus opens the bench's pty, whose latency timer is the bench's (as a
    ttyUSB's is read from sysfs) unless [devices.actuator] latency_timer_ms says otherwise."""
    from drivers.dynamixel.bus import DynamixelBus

    act = cfg.devices.actuator
    if twin is None:
        return DynamixelBus(act.port, act.baudrate, act.latency_timer_ms)
    latency = (cfg.devices.twin.latency_timer_ms if act.latency_timer_ms is None
               else act.latency_timer_ms)
    return DynamixelBus(twin.bench.port, act.baudrate, latency)


@contextlib.contextmanager
def open_servo_bus(cfg: Config, model: RobotModel, now):
    """The configured servo bus, open, for the commands that talk to the servos without the
    actuator (devices, calibrate tendons). On the twin its bench is started first, where it was
    left, and closed (its state kept) after the bus."""
    twin = make_twin(cfg, model, now) if cfg.devices.is_twin else None
    try:
        bus = build_bus(cfg, twin)
        bus.open()
        try:
            yield bus
        finally:
            bus.close()
    finally:
        if twin is not None:
            twin.close()


def build_actuator(cfg: Config, bus) -> TendonActuator:
    from drivers.dynamixel.actuator import DynamixelTendonActuator, DynamixelTendonSettings
    from drivers.dynamixel.turns import turns_path

    act = cfg.devices.actuator
    low, high = motor_stops_m(cfg.robot, model_from_config(cfg))
    return DynamixelTendonActuator(bus, DynamixelTendonSettings(
        ids=np.array(act.ids, int), calibration=load_tendon_calibration(cfg),
        length_min_m=low, length_max_m=high,
        max_speed_mps=cfg.controller.max_tendon_speed_mps, watchdog_s=act.watchdog_s,
        error_poll_s=act.error_poll_s,
        profile_velocity=act.profile_velocity or None,
        turns_path=turns_path(act.calibration),
        missed_replies_limit=act.missed_replies_limit,
        period_s=1.0 / cfg.controller.rate_hz))


def build_gripper(cfg: Config, bus) -> Gripper:
    from drivers.dynamixel.gripper import DynamixelGripper

    g = cfg.devices.gripper
    return DynamixelGripper(bus, g.id, g.open_position, g.closed_position)


def check_intrinsics(configured: Intrinsics, reported: Intrinsics) -> None:
    """The camera's own intrinsics must be the configured ones (within half a pixel)."""
    for name in ("width", "height"):
        if getattr(configured, name) != getattr(reported, name):
            raise ConfigError(f"camera.{name}: the config says {getattr(configured, name)}, the "
                              f"camera delivers {getattr(reported, name)}")
    for name in ("fx", "fy", "cx", "cy"):
        a, b = getattr(configured, name), getattr(reported, name)
        if abs(a - b) > INTRINSICS_TOLERANCE_PX:
            raise ConfigError(f"camera.{name}: the config says {a:g}, the camera reports {b:.3f} "
                              "(set the camera's own value)")


def open_devices(cfg: Config, model: RobotModel, now, *, start_lengths_m=None,
                 objects=None, read_deadline: bool = False) -> tuple[DeviceSet, RobotModel]:
    """Build and connect the configured devices. Returns them and the model with the camera's
    own intrinsics. DeviceError when a device does not answer; ConfigError when it disagrees
    with the configuration. read_deadline (for loops on the wall clock): the camera's reads
    keep their deadline whatever its driver does (app.devices.deadline_camera)."""
    d = cfg.devices
    if d.simulated:
        sim = make_sim_devices(cfg, model, now, start_lengths_m, objects)
        gripper = None
        if sim.plant.objects is not None:
            from drivers.sim.gripper import SimGripper

            gripper = SimGripper(sim.plant, now)
        camera = (DeadlineCamera(sim.camera, now, d.camera.max_frame_age_s) if read_deadline
                  else sim.camera)
        return DeviceSet(camera, sim.actuator, gripper, sim), model
    twin = make_twin(cfg, model, now, start_lengths_m, objects) if d.is_twin else None
    try:
        bus = build_bus(cfg, twin)
        camera = build_camera(cfg, now) if twin is None else twin.sim.camera
        devices = DeviceSet(camera, build_actuator(cfg, bus), None,
                            None if twin is None else twin.sim, twin)
    except BaseException:
        if twin is not None:
            twin.close()
        raise
    # On the twin the latency timer is the bench's, set on purpose ([devices.twin]).
    warning = bus.latency_warning() if twin is None else None
    if warning:
        print(f"warning: {warning}", file=sys.stderr)
    try:
        devices.actuator.connect()
        if d.gripper.type == "dynamixel":
            devices.gripper = build_gripper(cfg, bus)
            devices.gripper.connect()
        devices.camera.connect()
        check_intrinsics(model.intrinsics, devices.camera.intrinsics)
    except (DeviceError, ConfigError):
        devices.close()
        raise
    if read_deadline:
        devices.camera = DeadlineCamera(devices.camera, now, d.camera.max_frame_age_s)
    return devices, dataclasses.replace(model, intrinsics=devices.camera.intrinsics)
