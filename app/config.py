"""Typed configuration (dataclasses) loaded from TOML. Unknown keys and invalid values are errors
that name the key (e.g. ``camera.fx: must be > 0``).

One schema serves scenario files (experiments) and robot files (the app): sections robot, camera,
sim, controller, reference, run. Every key has a default except [reference] in a scenario.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from core.amorph import BALANCE_MODES
from core.servo_laws import LAWS
from drivers.cosserat_params import CosseratParams


class ConfigError(ValueError):
    """An invalid configuration; the message names the offending key."""


@dataclass
class ExtraMarker:
    """One more marker on a section's tip, for when its own turns away from the camera. The
    extra markers carry the ids after the sections' own, in the order listed: with 2 sections,
    the first extra marker is id 2, the next id 3."""

    section: int                       # 1-based: the tip it sits on
    offset_m: list[float]              # its centre in the tip frame
    # The way it faces, in the tip frame; None: along offset_m (a marker on the tip ring).
    normal: list[float] | None = None


@dataclass
class RobotConfig:
    sections: int = 2
    tendon_radius_m: float = 0.02
    length_min_m: float = 0.08
    length_max_m: float = 0.20
    body_radius_m: float = 0.025
    marker_size_m: float = 0.03
    # Marker centre in each section's tip frame: on a 10 mm stand-off from the body surface (so
    # that the next section cannot hide it), facing the camera at rest.
    marker_offset_m: list[float] = field(default_factory=lambda: [0.0, 0.035, 0.0])
    extra_markers: list[ExtraMarker] = field(default_factory=list)
    # What the tendons can hold (core.reach): a section's length with every tendon slack, and
    # how far a tendon may be longer than the centreline per m the section is shortened.
    # `python -m app calibrate reach` identifies both from the plant. None: no coupling.
    reach_rest_length_m: float | None = None
    reach_bend_coupling: float | None = None
    reach_gravity_coupling_m_per_nm: float = 0.0   # d L0 / EI: what the weight carried costs
    section_mass_kg: float = 0.0         # one section, weighed (for gravity's part of the reach)


@dataclass
class CameraConfig:
    # A calibration file written by `python -m app calibrate camera` (its [camera]
    # base_position_m and base_wxyz replace these), relative to the config file.
    calibration: str | None = None
    width: int = 1280
    height: int = 720
    fx: float = 910.0
    fy: float = 910.0
    cx: float = 640.0
    cy: float = 360.0
    base_position_m: list[float] = field(default_factory=lambda: [0.0, -0.25, 0.7])
    base_wxyz: list[float] = field(default_factory=lambda: [0.7071068, -0.7071068, 0.0, 0.0])
    # Markers searched in windows around where they are predicted (core.marker_tracker), the
    # whole frame every full_frame_every frames and whenever one is missing; "full_frame": always.
    tracking: str = "windows"
    full_frame_every: int = 150
    # Set from the calibration file, never from TOML: (base_position_m, base_wxyz) that the
    # controller uses in place of the configured ones. The simulated camera stays where the
    # configured pose and [sim] camera_*_error put it.
    calibrated_pose: tuple | None = field(default=None, metadata={"internal": True})

    def pose(self) -> tuple[list[float], list[float]]:
        """(base_position_m, base_wxyz) the controller uses: calibrated when a calibration was
        applied."""
        return self.calibrated_pose or (self.base_position_m, self.base_wxyz)


@dataclass
class SimConfig:
    # The simulated robot: "pcc", the controller's own model with a radius error and a lag
    # (drivers.sim_world); "cosserat", a soft rod with tendons and gravity (drivers.sim_cosserat,
    # needs the cosserat extra: pip install -e '.[cosserat]').
    plant: str = "pcc"
    cosserat: CosseratParams = field(default_factory=CosseratParams)
    seed: int = 0
    tendon_radius_error: float = 0.10
    actuator_time_constant_s: float = 0.3
    image_noise_std: float = 2.0
    depth_subpixel_std: float = 0.08
    depth_dropout: float = 0.01
    gravity_sag: float = 0.0
    # The true camera differs from the configured one by this much (calibration must find it):
    # a translation in the camera frame, and x-y-z angles applied on the left of the rotation.
    camera_position_error_m: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    camera_rotation_error_deg: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    # What a lab's hardware adds (all off here; static/scenarios/realistic_*.toml turns them on):
    motor_deadband_m: float = 0.0        # friction: a motor stops this close to its setpoint
    tendon_backlash_m: float = 0.0       # play between a motor's spool and its tendon
    camera_latency_s: float = 0.0        # capture to delivery
    camera_jitter_s: float = 0.0         # a further delay, uniform in [0, jitter], per frame
    camera_drop_rate: float = 0.0        # fraction of reads that get no frame
    marker_occlusion_rate: float = 0.0   # fraction of frames in which a cable crosses a marker


@dataclass
class ControllerConfig:
    # The servo law (core.servo_laws): "paper" (the whole shape), "end_effector" (the tip
    # only), "broyden" (model-free, the Jacobian learnt online), "integral" (the paper's law
    # with integral action against friction, backlash and gravity).
    law: str = "paper"
    gain: float = 0.5
    rate_hz: float = 10.0
    max_tendon_speed_mps: float = 0.02
    settle_threshold_px: float = 3.0      # "settled": every section's pixel error below this
    settle_threshold_mm: float = 3.0      # ... and every depth error below this
    # Unsettled, and the error has not fallen by 5 % for this long: the reference is out of
    # reach; the loop holds and names the section.
    stall_timeout_s: float = 4.0


@dataclass
class ArcSpec:
    length_m: float
    curvature_per_m: float
    direction_deg: float


@dataclass
class ReferenceConfig:
    """One of: arcs, tendon_lengths_m, or a goal for the reference-shape solver (goal_point_m in
    the camera frame, or goal_pixel with goal_depth_m or plane = true) with its options."""

    arcs: list[ArcSpec] | None = None
    tendon_lengths_m: list[list[float]] | None = None
    goal_point_m: list[float] | None = None
    goal_pixel: list[float] | None = None
    goal_depth_m: float | None = None
    plane: bool = False
    balance: str = "curvature"
    tangent: list[float] | None = None
    tangent_weight: float | None = None     # none: the tangent is a hard constraint
    obstacles: str | None = None            # obstacle file, relative to the scenario file
    clearance_m: float = 0.035
    max_bend_deg: float = 90.0

    @property
    def is_goal(self) -> bool:
        return self.goal_point_m is not None or self.goal_pixel is not None


@dataclass
class RunConfig:
    duration_s: float = 30.0
    start: str = "retracted"
    start_tendon_lengths_m: list[list[float]] | None = None


CAMERA_TYPES = ("sim", "realsense", "replay")
ACTUATOR_TYPES = ("sim", "dynamixel")
GRIPPER_TYPES = ("none", "sim", "dynamixel")


@dataclass
class CameraDeviceConfig:
    type: str = "sim"               # sim | realsense | replay
    serial: str = ""                # realsense: which device ("" = the only one)
    fps: int = 30                   # realsense: colour and depth rate (width, height: [camera])
    path: str = ""                  # replay: a RealSense recording (.db3), relative to the file
    repeat: bool = False            # replay: play it again and again
    # A frame older than this (capture to use) is not used: a D435 at 30 Hz delivers frames
    # 40-80 ms old.
    max_frame_age_s: float = 0.15
    read_timeout_s: float | None = None   # deadline of one read (None: one control period)
    # Reads in a row that may get no frame while the robot runs (each such cycle holds the
    # tendons) before the loop faults: a camera drops a frame now and then, a dead one stays.
    missed_frames_limit: int = 3
    min_depth_m: float = 0.1        # a marker's depth outside [min, max] is rejected
    max_depth_m: float = 3.0


@dataclass
class ActuatorDeviceConfig:
    type: str = "sim"               # sim | dynamixel
    port: str = "/dev/ttyUSB0"      # a device path or a pyserial URL
    baudrate: int = 57600
    ids: list[list[int]] = field(default_factory=lambda: [[1, 2, 3], [4, 5, 6]])
    spool_radius_m: float = 0.01
    calibration: str = "tendons.toml"   # length_at_zero_m, zero_ticks (relative to the file)
    # +1: shortening the tendon winds the spool to higher ticks; -1 where a servo is mounted
    # the other way round. None: every servo +1.
    directions: list[list[int]] | None = None
    watchdog_s: float = 0.5         # the servos stop by themselves when the host is this silent
    profile_velocity: int = 0       # X-series units of 0.229 rpm; 0: the servo's fastest
    error_poll_s: float = 0.25      # hardware error status read at least this often


@dataclass
class GripperDeviceConfig:
    type: str = "none"              # none | sim | dynamixel (on the tendon actuator's bus)
    id: int = 7
    open_position: int = 2048       # goal position ticks
    closed_position: int = 1024


@dataclass
class DevicesConfig:
    """Which drivers the app and the runners use: the simulated twins or real hardware."""

    camera: CameraDeviceConfig = field(default_factory=CameraDeviceConfig)
    actuator: ActuatorDeviceConfig = field(default_factory=ActuatorDeviceConfig)
    gripper: GripperDeviceConfig = field(default_factory=GripperDeviceConfig)

    @property
    def simulated(self) -> bool:
        return self.camera.type == "sim"


@dataclass
class AppConfig:
    marker_loss_timeout_s: float = 1.0   # a marker lost longer than this faults the loop
    stream_fps: float = 16.0             # camera image to the browser (>= 15 with margin)
    stream_scale: float = 0.5            # ... at this fraction of the camera's resolution
    image_plane_distance_m: float = 1.5  # the clickable camera image stands behind the robot
    realtime_priority: int = 50          # SCHED_FIFO priority of the control thread; 0: normal
    # The one folder (relative to the working directory) where the browser may have files
    # written: recordings and task files.
    files_folder: str = "runs"


@dataclass
class Config:
    robot: RobotConfig = field(default_factory=RobotConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    reference: ReferenceConfig | None = None
    run: RunConfig = field(default_factory=RunConfig)
    devices: DevicesConfig = field(default_factory=DevicesConfig)
    app: AppConfig = field(default_factory=AppConfig)


START_MODES = ("retracted", "given")
TRACKING_MODES = ("windows", "full_frame")
PLANTS = ("pcc", "cosserat")
MAX_TENDON_SPEED_MPS = 0.2      # a tendon motor faster than this is no soft robot's
MAX_DURATION_S = 3600.0
DYNAMIXEL_BAUDRATES = (9600, 57600, 115200, 1000000, 2000000, 3000000, 4000000)

# ---------------------------------------------------------------- generic strict loading


def _type_name(tp) -> str:
    return getattr(tp, "__name__", str(tp))


def _coerce(value, tp, key: str):
    """Check `value` against annotation `tp`; ints are accepted for floats."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        options = typing.get_args(tp)
        if value is None and type(None) in options:
            return None
        inner = [o for o in options if o is not type(None)]
        return _coerce(value, inner[0], key)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a table")
        return build(tp, value, key)
    if origin is list:
        (item,) = typing.get_args(tp)
        if not isinstance(value, list):
            raise ConfigError(f"{key}: expected a list")
        return [_coerce(v, item, f"{key}[{i}]") for i, v in enumerate(value)]
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{key}: must be finite")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
        return value
    raise ConfigError(f"{key}: unsupported type {_type_name(tp)}")


def build(cls, data: dict, prefix: str = ""):
    """Construct dataclass `cls` from a dict, refusing unknown keys and wrong types."""
    hints = typing.get_type_hints(cls)
    fields = [f for f in dataclasses.fields(cls) if not f.metadata.get("internal")]
    names = {f.name for f in fields}
    for key in data:
        if key not in names:
            where = f"{prefix}.{key}" if prefix else key
            known = ", ".join(sorted(names))
            raise ConfigError(f"{where}: unknown key (known here: {known})")
    kwargs = {}
    for f in fields:
        where = f"{prefix}.{f.name}" if prefix else f.name
        if f.name in data:
            kwargs[f.name] = _coerce(data[f.name], hints[f.name], where)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{where}: required")
    return cls(**kwargs)


# ---------------------------------------------------------------- validation


def _require(cond: bool, key: str, message: str) -> None:
    if not cond:
        raise ConfigError(f"{key}: {message}")


def _check_cosserat(c: CosseratParams) -> None:
    key = "sim.cosserat."
    _require(4 <= c.elements_per_section <= 100, key + "elements_per_section",
             "must be between 4 and 100")
    # 2e-4 s already gives wrong tendon tensions (the servo's damping on a light node).
    _require(0 < c.time_step_s <= 1.5e-4, key + "time_step_s", "must be in (0, 1.5e-4] s")
    for name in ("axial_stiffness_n", "bending_stiffness_nm2", "shear_stiffness_n",
                 "torsional_stiffness_nm2", "mass_per_section_kg", "servo_stiffness_n_per_m"):
        _require(math.isfinite(getattr(c, name)) and getattr(c, name) > 0, key + name,
                 "must be > 0")
    for name in ("gravity_mps2", "damping_per_s", "servo_damping_ns_per_m", "settle_s"):
        _require(math.isfinite(getattr(c, name)) and getattr(c, name) >= 0, key + name,
                 "must be >= 0")
    stiff, damp = c.servo_step_numbers()
    _require(stiff <= 0.5, key + "servo_stiffness_n_per_m",
             f"too stiff for time_step_s (sqrt(k/m) dt = {stiff:.2f} > 0.5, m the lightest "
             "node's mass): lower it or the time step")
    _require(damp <= 0.15, key + "servo_damping_ns_per_m",
             f"too high for time_step_s (c dt / m = {damp:.2f} > 0.15, m the lightest node's "
             "mass): the tensions would chatter")


def validate(cfg: Config, *, need_reference: bool) -> Config:
    """Check values and cross-key consistency. Returns cfg for chaining."""
    r, c, s, k, run = cfg.robot, cfg.camera, cfg.sim, cfg.controller, cfg.run
    _require(1 <= r.sections <= 8, "robot.sections", "must be between 1 and 8")
    _require(0 < r.tendon_radius_m <= 0.2, "robot.tendon_radius_m", "must be in (0, 0.2] m")
    _require(0 < r.length_min_m < r.length_max_m, "robot.length_min_m",
             "must be > 0 and below robot.length_max_m")
    _require(r.length_max_m <= 1.0, "robot.length_max_m", "must be at most 1 m")
    _require(r.body_radius_m > 0, "robot.body_radius_m", "must be > 0")
    _require(r.marker_size_m > 0, "robot.marker_size_m", "must be > 0")
    _require(len(r.marker_offset_m) == 3, "robot.marker_offset_m", "must have 3 numbers")
    # The detector reads DICT_4X4_50: ids 0..49.
    _require(r.sections + len(r.extra_markers) <= 50, "robot.extra_markers",
             "at most 50 markers in all (the marker dictionary's size)")
    for i, em in enumerate(r.extra_markers):
        key = f"robot.extra_markers[{i}]"
        _require(1 <= em.section <= r.sections, key + ".section",
                 f"must be between 1 and {r.sections}")
        _require(len(em.offset_m) == 3 and all(math.isfinite(v) for v in em.offset_m)
                 and 0 < np.linalg.norm(em.offset_m) <= 0.2, key + ".offset_m",
                 "must be 3 finite numbers, at most 0.2 m from the tip (and not at it)")
        if em.normal is not None:
            _require(len(em.normal) == 3 and all(math.isfinite(v) for v in em.normal)
                     and np.linalg.norm(em.normal) > 1e-6, key + ".normal",
                     "must be a non-zero direction of 3 finite numbers")
    _require((r.reach_rest_length_m is None) == (r.reach_bend_coupling is None),
             "robot.reach_bend_coupling", "give both reach_rest_length_m and reach_bend_coupling, "
             "or neither")
    if r.reach_bend_coupling is not None:
        _require(0 < r.reach_bend_coupling <= 2, "robot.reach_bend_coupling", "must be in (0, 2]")
        _require(r.length_min_m < r.reach_rest_length_m <= 2 * r.length_max_m,
                 "robot.reach_rest_length_m", "must be above robot.length_min_m and at most "
                 "twice robot.length_max_m")
    _require(0 <= r.reach_gravity_coupling_m_per_nm <= 100,
             "robot.reach_gravity_coupling_m_per_nm", "must be in [0, 100] m/(N m)")
    _require(0 <= r.section_mass_kg <= 10, "robot.section_mass_kg", "must be in [0, 10] kg")
    _require(c.width > 0 and c.height > 0, "camera.width", "image size must be positive")
    _require(c.fx > 0, "camera.fx", "must be > 0")
    _require(c.tracking in TRACKING_MODES, "camera.tracking",
             f"must be one of {', '.join(TRACKING_MODES)}")
    _require(1 <= c.full_frame_every <= 1000, "camera.full_frame_every", "must be in [1, 1000]")
    _require(c.fy > 0, "camera.fy", "must be > 0")
    _require(len(c.base_position_m) == 3, "camera.base_position_m", "must have 3 numbers")
    _require(c.base_position_m[2] > 0, "camera.base_position_m",
             "the robot base must be in front of the camera (z > 0)")
    _require(len(c.base_wxyz) == 4 and np.linalg.norm(c.base_wxyz) > 1e-6, "camera.base_wxyz",
             "must be a non-zero quaternion (w, x, y, z)")
    _require(-0.5 < s.tendon_radius_error < 1.0, "sim.tendon_radius_error",
             "must be in (-0.5, 1.0)")
    _require(s.actuator_time_constant_s >= 0, "sim.actuator_time_constant_s", "must be >= 0")
    _require(s.image_noise_std >= 0, "sim.image_noise_std", "must be >= 0")
    _require(s.depth_subpixel_std >= 0, "sim.depth_subpixel_std", "must be >= 0")
    _require(0 <= s.depth_dropout < 0.5, "sim.depth_dropout", "must be in [0, 0.5)")
    _require(0 <= s.gravity_sag < 1, "sim.gravity_sag", "must be in [0, 1)")
    _require(s.plant in PLANTS, "sim.plant", f"must be one of {', '.join(PLANTS)}")
    _require(0 <= s.motor_deadband_m <= 0.01, "sim.motor_deadband_m", "must be in [0, 0.01] m")
    _require(0 <= s.tendon_backlash_m <= 0.01, "sim.tendon_backlash_m", "must be in [0, 0.01] m")
    _require(s.camera_latency_s >= 0 and s.camera_jitter_s >= 0, "sim.camera_latency_s",
             "latency and jitter must be >= 0")
    _require(k.rate_hz <= 0 or s.camera_latency_s + s.camera_jitter_s < 1.0 / k.rate_hz,
             "sim.camera_latency_s",
             "latency + jitter must be below one control period (the simulated camera cannot "
             "capture before the last command)")
    _require(0 <= s.camera_drop_rate < 0.5, "sim.camera_drop_rate", "must be in [0, 0.5)")
    _require(0 <= s.marker_occlusion_rate < 0.5, "sim.marker_occlusion_rate",
             "must be in [0, 0.5)")
    _check_cosserat(s.cosserat)
    _require(k.rate_hz > 0, "controller.rate_hz", "must be > 0")
    _require(1 <= k.rate_hz <= 200, "controller.rate_hz", "must be in [1, 200] Hz")
    _require(k.gain > 0, "controller.gain", "must be > 0")
    # The discrete loop e <- (1 - gain / rate) e overshoots once gain exceeds the rate.
    _require(k.gain <= k.rate_hz, "controller.gain",
             f"must be at most controller.rate_hz ({k.rate_hz:g}): beyond it each step "
             "overshoots the reference")
    _require(0 < k.max_tendon_speed_mps <= MAX_TENDON_SPEED_MPS,
             "controller.max_tendon_speed_mps", f"must be in (0, {MAX_TENDON_SPEED_MPS}] m/s")
    _require(0 < k.settle_threshold_px <= 100, "controller.settle_threshold_px",
             "must be in (0, 100] px")
    _require(k.law in LAWS, "controller.law", f"must be one of {', '.join(LAWS)}")
    _require(0.5 <= k.stall_timeout_s <= 600, "controller.stall_timeout_s",
             "must be in [0.5, 600] s")
    _require(0 < k.settle_threshold_mm <= 100, "controller.settle_threshold_mm",
             "must be in (0, 100] mm")
    _require(0 < run.duration_s <= MAX_DURATION_S, "run.duration_s",
             f"must be in (0, {MAX_DURATION_S:g}] s")
    _validate_devices(cfg)
    _require(len(s.camera_position_error_m) == 3, "sim.camera_position_error_m",
             "must have 3 numbers")
    _require(len(s.camera_rotation_error_deg) == 3, "sim.camera_rotation_error_deg",
             "must have 3 numbers")
    _require(0 < cfg.app.marker_loss_timeout_s <= 10, "app.marker_loss_timeout_s",
             "must be in (0, 10] s")
    _require(0 < cfg.app.stream_fps <= 60, "app.stream_fps", "must be in (0, 60]")
    _require(0.1 <= cfg.app.stream_scale <= 1.0, "app.stream_scale", "must be in [0.1, 1]")
    _require(cfg.app.image_plane_distance_m > 0, "app.image_plane_distance_m", "must be > 0")
    _require(0 <= cfg.app.realtime_priority <= 99, "app.realtime_priority",
             "must be in [0, 99] (0: normal scheduling)")
    _require(run.start in START_MODES, "run.start", f"must be one of {', '.join(START_MODES)}")
    if run.start == "given":
        _require(run.start_tendon_lengths_m is not None, "run.start_tendon_lengths_m",
                 'required when run.start = "given"')
        _check_lengths(run.start_tendon_lengths_m, cfg, "run.start_tendon_lengths_m")
    if need_reference:
        _require(cfg.reference is not None, "reference", "required")
    if cfg.reference is not None:
        if cfg.reference.is_goal:
            _check_goal(cfg.reference)
        else:
            reference_lengths_m(cfg)  # raises with the key on a bad reference
    return cfg


def _validate_devices(cfg: Config) -> None:
    d = cfg.devices
    cam, act, grip = d.camera, d.actuator, d.gripper
    _require(cam.type in CAMERA_TYPES, "devices.camera.type",
             f"must be one of {', '.join(CAMERA_TYPES)}")
    _require(act.type in ACTUATOR_TYPES, "devices.actuator.type",
             f"must be one of {', '.join(ACTUATOR_TYPES)}")
    _require(grip.type in GRIPPER_TYPES, "devices.gripper.type",
             f"must be one of {', '.join(GRIPPER_TYPES)}")
    _require(cam.type != "replay" or cam.path != "", "devices.camera.path",
             'a replay camera needs the path of a recording (.db3)')
    # The simulated camera sees only the simulated robot, and the simulated robot is seen only
    # by it: a mix would servo one robot on images of another.
    _require((cam.type == "sim") == (act.type == "sim"), "devices.actuator.type",
             'a simulated camera goes with the simulated actuator ("sim" for both), and a real '
             "camera with a real actuator")
    _require(grip.type != "sim" or act.type == "sim", "devices.gripper.type",
             '"sim" needs the simulated robot (devices.actuator.type = "sim")')
    _require(grip.type != "dynamixel" or act.type == "dynamixel", "devices.gripper.type",
             '"dynamixel" sits on the tendon bus: devices.actuator.type must be "dynamixel"')
    _require(0 < cam.fps <= 90, "devices.camera.fps", "must be in (0, 90]")
    _require(0 < cam.max_frame_age_s <= 2.0, "devices.camera.max_frame_age_s",
             "must be in (0, 2] s")
    _require(1 <= cam.missed_frames_limit <= 30, "devices.camera.missed_frames_limit",
             "must be between 1 and 30")
    _require(0 < cam.min_depth_m < cam.max_depth_m <= 20, "devices.camera.min_depth_m",
             "must be > 0 and below devices.camera.max_depth_m (at most 20 m)")
    if cam.read_timeout_s is not None:
        _require(0 < cam.read_timeout_s <= 2.0, "devices.camera.read_timeout_s",
                 "must be in (0, 2] s")
    if act.type == "dynamixel":
        _require(len(act.ids) == cfg.robot.sections and all(len(r) == 3 for r in act.ids),
                 "devices.actuator.ids",
                 f"needs {cfg.robot.sections} lists of 3 servo ids (one per tendon)")
        flat = [i for row in act.ids for i in row]
        _require(all(0 <= i <= 252 for i in flat), "devices.actuator.ids",
                 "servo ids are 0 to 252")
        _require(len(set(flat)) == len(flat), "devices.actuator.ids", "an id appears twice")
        if grip.type == "dynamixel":
            _require(grip.id not in flat, "devices.gripper.id",
                     "is also a tendon servo's id")
        _require(act.watchdog_s >= 3.0 / cfg.controller.rate_hz, "devices.actuator.watchdog_s",
                 "must be at least three control periods (the loop talks to the servos once "
                 "a period)")
    _require(act.baudrate in DYNAMIXEL_BAUDRATES, "devices.actuator.baudrate",
             f"must be one of {', '.join(map(str, DYNAMIXEL_BAUDRATES))}")
    _require(0.001 <= act.spool_radius_m <= 0.1, "devices.actuator.spool_radius_m",
             "must be in [0.001, 0.1] m")
    if act.directions is not None:
        _require(np.array(act.directions).shape == (cfg.robot.sections, 3)
                 and all(v in (-1, 1) for row in act.directions for v in row),
                 "devices.actuator.directions", "needs one +1 or -1 per servo, shaped as ids")
    _require(0.02 <= act.watchdog_s <= 2.5, "devices.actuator.watchdog_s",
             "must be in [0.02, 2.5] s (the servos count it in units of 20 ms)")
    _require(0 <= act.profile_velocity <= 32767, "devices.actuator.profile_velocity",
             "must be in [0, 32767]")
    _require(0.02 <= act.error_poll_s <= 0.5, "devices.actuator.error_poll_s",
             "must be in [0.02, 0.5] s (at least twice a second)")
    _require(0 <= grip.id <= 252, "devices.gripper.id", "servo ids are 0 to 252")


def _check_goal(ref: ReferenceConfig) -> None:
    kinds = [n for n in ("arcs", "tendon_lengths_m", "goal_point_m", "goal_pixel")
             if getattr(ref, n) is not None]
    _require(len(kinds) == 1, "reference",
             "give exactly one of arcs, tendon_lengths_m, goal_point_m, goal_pixel")
    if ref.goal_point_m is not None:
        _require(len(ref.goal_point_m) == 3, "reference.goal_point_m", "must have 3 numbers")
        _require(ref.goal_depth_m is None and not ref.plane, "reference.goal_point_m",
                 "a 3-D goal takes no goal_depth_m or plane")
    else:
        _require(len(ref.goal_pixel) == 2, "reference.goal_pixel", "must have 2 numbers")
        _require((ref.goal_depth_m is not None) != ref.plane, "reference.goal_pixel",
                 "needs either goal_depth_m or plane = true")
        if ref.goal_depth_m is not None:
            _require(ref.goal_depth_m > 0, "reference.goal_depth_m", "must be > 0")
    _require(ref.balance in BALANCE_MODES, "reference.balance",
             f"must be one of {', '.join(BALANCE_MODES)}")
    if ref.tangent is not None:
        _require(len(ref.tangent) == 3 and np.linalg.norm(ref.tangent) > 0, "reference.tangent",
                 "must be a non-zero 3-vector")
    if ref.tangent_weight is not None:
        _require(ref.tangent_weight >= 0, "reference.tangent_weight", "must be >= 0")
    _require(ref.clearance_m >= 0, "reference.clearance_m", "must be >= 0")
    _require(0 < ref.max_bend_deg < 180, "reference.max_bend_deg", "must be in (0, 180)")


def _check_lengths(lengths, cfg: Config, key: str) -> np.ndarray:
    r = cfg.robot
    _require(len(lengths) == r.sections, key,
             f"needs one entry per section ({r.sections}), got {len(lengths)}")
    arr = np.array(lengths, float)
    _require(arr.shape == (r.sections, 3), key, "each entry must be [l1, l2, l3]")
    tol = 1e-9
    bad = np.argwhere((arr < r.length_min_m - tol) | (arr > r.length_max_m + tol))
    if len(bad):
        i, j = bad[0]
        raise ConfigError(
            f"{key}: section {i + 1} tendon {j + 1} length {arr[i, j]:.4f} m is outside the limits "
            f"[{r.length_min_m}, {r.length_max_m}] m")
    return arr


def reference_lengths_m(cfg: Config) -> np.ndarray:
    """The reference as tendon lengths (N, 3) by the model's tendon radius, validated."""
    from core.tendons import lengths_from_arc

    ref = cfg.reference
    if ref is None:
        raise ConfigError("reference: required")
    if ref.is_goal:
        raise ConfigError("reference: a goal needs the solver (app.reference.reference_lengths)")
    given = [name for name in ("arcs", "tendon_lengths_m") if getattr(ref, name) is not None]
    _require(len(given) == 1, "reference",
             "give exactly one of arcs, tendon_lengths_m, goal_point_m, goal_pixel")
    if ref.tendon_lengths_m is not None:
        return _check_lengths(ref.tendon_lengths_m, cfg, "reference.tendon_lengths_m")
    arcs = ref.arcs
    _require(len(arcs) == cfg.robot.sections, "reference.arcs",
             f"needs one arc per section ({cfg.robot.sections}), got {len(arcs)}")
    for i, a in enumerate(arcs):
        _require(a.length_m > 0, f"reference.arcs[{i}].length_m", "must be > 0")
        _require(a.curvature_per_m >= 0, f"reference.arcs[{i}].curvature_per_m", "must be >= 0")
    lengths = lengths_from_arc(
        np.array([a.length_m for a in arcs]), np.array([a.curvature_per_m for a in arcs]),
        np.deg2rad([a.direction_deg for a in arcs]), cfg.robot.tendon_radius_m)
    return _check_lengths(lengths.tolist(), cfg, "reference.arcs")


def read_toml(path: str | Path) -> dict:
    """The table in a TOML file; a missing or malformed file is a ConfigError naming it."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError as exc:
        raise ConfigError(f"{path}: no such file") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from exc
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read ({exc.strerror})") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from exc


def resolve_paths(cfg: Config, folder: Path) -> Config:
    """Make the file paths in a configuration absolute: relative ones are relative to the
    folder of the file they were written in. Applies a camera calibration file."""
    def absolute(p: str) -> str:
        return str((folder / p).resolve())

    if cfg.reference is not None and cfg.reference.obstacles is not None:
        cfg.reference.obstacles = absolute(cfg.reference.obstacles)
    if cfg.devices.camera.path:
        cfg.devices.camera.path = absolute(cfg.devices.camera.path)
    cfg.devices.actuator.calibration = absolute(cfg.devices.actuator.calibration)
    if cfg.camera.calibration is not None:
        cfg.camera.calibration = absolute(cfg.camera.calibration)
        apply_camera_calibration(cfg, cfg.camera.calibration)
    return cfg


def apply_camera_calibration(cfg: Config, path: str | Path) -> Config:
    """Take [camera] base_position_m and base_wxyz from a calibration file (what `calibrate
    camera` writes); any other key there is an error."""
    data = read_toml(path)
    cam = data.get("camera")
    if not isinstance(cam, dict) or set(data) - {"camera", "calibration"}:
        raise ConfigError(f"{path}: a camera calibration holds a [camera] table "
                          "(base_position_m, base_wxyz) and optionally [calibration]")
    for key in cam:
        if key not in ("base_position_m", "base_wxyz"):
            raise ConfigError(f"{path}: camera.{key}: unknown key (known here: "
                              "base_position_m, base_wxyz)")
    pose = []
    for key, size in (("base_position_m", 3), ("base_wxyz", 4)):
        if key not in cam:
            raise ConfigError(f"{path}: camera.{key}: required")
        value = _coerce(cam[key], list[float], f"{path}: camera.{key}")
        _require(len(value) == size, f"{path}: camera.{key}", f"must have {size} numbers")
        pose.append(value)
    _require(pose[0][2] > 0, f"{path}: camera.base_position_m",
             "the robot base must be in front of the camera (z > 0)")
    _require(np.linalg.norm(pose[1]) > 1e-6, f"{path}: camera.base_wxyz",
             "must be a non-zero quaternion")
    cfg.camera.calibrated_pose = (pose[0], pose[1])
    cfg.camera.calibration = str(path)
    return cfg


def load_config(path: str | Path | None, *, need_reference: bool = False) -> Config:
    """Load and validate a TOML file (None: all defaults)."""
    if path is None:
        return validate(Config(), need_reference=need_reference)
    path = Path(path)
    cfg = resolve_paths(build(Config, read_toml(path)), path.parent)
    return validate(cfg, need_reference=need_reference)


def loads_config(text: str, *, need_reference: bool = False) -> Config:
    """Load and validate TOML text."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML ({exc})") from exc
    return validate(build(Config, data), need_reference=need_reference)


def to_dict(cfg: Config) -> dict:
    """Plain dict of the configuration (None values dropped), for JSON records."""
    def strip(v):
        if isinstance(v, dict):
            return {k: strip(x) for k, x in v.items() if x is not None}
        if isinstance(v, list):
            return [strip(x) for x in v]
        return v
    return strip(dataclasses.asdict(cfg))
