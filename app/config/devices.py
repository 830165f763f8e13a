"""[devices]: which drivers the app and the runners use (the simulated twins or hardware), with
each device's own settings."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from app.config.errors import require as _require

CAMERA_TYPES = ("sim", "realsense", "replay")
ACTUATOR_TYPES = ("sim", "dynamixel")
GRIPPER_TYPES = ("none", "sim", "dynamixel")
DYNAMIXEL_BAUDRATES = (9600, 57600, 115200, 1000000, 2000000, 3000000, 4000000)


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
    profile_velocity: int = 0       # X-series units of 0.229 rpm; 0: from the tendon speed limit
    error_poll_s: float = 0.25      # hardware error status read at least this often
    # The USB adapter's latency timer (ms): None reads it from sysfs for a /dev/ttyUSB port,
    # else takes the FTDI default of 16 ms (a pty, a URL).
    latency_timer_ms: float | None = None
    # Cycles in a row whose servo positions cannot be read before the loop faults (each such
    # cycle is counted and shown; a hardware error bit faults at once).
    missed_replies_limit: int = 3


@dataclass
class GripperDeviceConfig:
    type: str = "none"              # none | sim | dynamixel (on the tendon actuator's bus)
    id: int = 7
    open_position: int = 2048       # goal position ticks
    closed_position: int = 1024


TWIN_PORT = "twin"


@dataclass
class TwinDeviceConfig:
    """The digital twin's bench ([devices.actuator] type = "dynamixel", port = "twin"): emulated
    servos on a pty whose horns drive the simulated robot. The baud rate is the actuator's."""

    latency_timer_ms: float = 1.0   # the emulated USB adapter's (an FTDI ships with 16)
    return_delay_us: int = 500      # every servo's Return Delay Time (the e-Manual's default)
    garble_rate: float = 0.0        # per reply byte: one bit flipped
    loss_rate: float = 0.0          # per reply: never sent
    seed: int = 0                   # the noisy line's
    power_cut_at_s: float | None = None   # the servos lose power this long after the start...
    power_cut_for_s: float = 1.0          # ...for this long, and come back with turns lost
    # The emulated servos in a process of their own (false, the default), as hardware is; true:
    # on a thread of the program (its load and freezes are then the bench's too).
    in_process: bool = False
    # Where the bench keeps its horns between runs (relative to the file; "" : beside the
    # tendons calibration, as <calibration>.twin.json).
    state: str = ""


@dataclass
class DevicesConfig:
    """Which drivers the app and the runners use: the simulated twins or real hardware."""

    camera: CameraDeviceConfig = field(default_factory=CameraDeviceConfig)
    actuator: ActuatorDeviceConfig = field(default_factory=ActuatorDeviceConfig)
    gripper: GripperDeviceConfig = field(default_factory=GripperDeviceConfig)
    twin: TwinDeviceConfig = field(default_factory=TwinDeviceConfig)

    @property
    def simulated(self) -> bool:
        """Every device simulated: a headless run may go on the simulated clock."""
        return self.camera.type == "sim" and self.actuator.type == "sim"

    @property
    def is_twin(self) -> bool:
        """The real Dynamixel driver on the digital twin's emulated bench (the wall clock)."""
        return self.actuator.type == "dynamixel" and self.actuator.port == TWIN_PORT

    @property
    def sim_world(self) -> bool:
        """A simulated robot is rendered for the camera: fully simulated, or the twin."""
        return self.camera.type == "sim"



def validate_devices(d: DevicesConfig, sections: int, rate_hz: float, tendons: int = 3) -> None:
    """sections: the robot's (one servo row each), tendons: a section's (one servo each);
    rate_hz: the control rate (the servos' watchdog must outlast three periods)."""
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
    # by it: a mix would servo one robot on images of another. The twin's horns drive the
    # simulated robot, so a simulated camera sees what the twin's servos do.
    twin = act.type == "dynamixel" and act.port == TWIN_PORT
    _require((cam.type == "sim") == (act.type == "sim" or twin), "devices.actuator.type",
             'a simulated camera goes with the simulated actuator ("sim" for both) or the '
             'digital twin (type = "dynamixel", port = "twin"), and a real camera with a real '
             "actuator")
    _require(grip.type != "sim" or act.type == "sim", "devices.gripper.type",
             '"sim" needs the simulated robot (devices.actuator.type = "sim")')
    _require(grip.type != "dynamixel" or act.type == "dynamixel", "devices.gripper.type",
             '"dynamixel" sits on the tendon bus: devices.actuator.type must be "dynamixel"')
    _validate_camera_device(cam)
    _validate_actuator(act, grip, sections, tendons, rate_hz)
    _validate_twin(d.twin)
    _require(0 <= grip.id <= 252, "devices.gripper.id", "servo ids are 0 to 252")


def _validate_camera_device(cam: CameraDeviceConfig) -> None:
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


def _validate_actuator(act: ActuatorDeviceConfig, grip: GripperDeviceConfig, sections: int,
                       tendons: int, rate_hz: float) -> None:
    if act.type == "dynamixel":
        _require(len(act.ids) == sections and all(len(r) == tendons for r in act.ids),
                 "devices.actuator.ids",
                 f"needs {sections} lists of {tendons} servo ids (one per tendon, in the order "
                 "of the section's tendon angles)")
        flat = [i for row in act.ids for i in row]
        _require(all(0 <= i <= 252 for i in flat), "devices.actuator.ids",
                 "servo ids are 0 to 252")
        _require(len(set(flat)) == len(flat), "devices.actuator.ids", "an id appears twice")
        if grip.type == "dynamixel":
            _require(grip.id not in flat, "devices.gripper.id",
                     "is also a tendon servo's id")
        _require(act.watchdog_s >= 3.0 / rate_hz, "devices.actuator.watchdog_s",
                 "must be at least three control periods (the loop talks to the servos once "
                 "a period)")
    _require(act.baudrate in DYNAMIXEL_BAUDRATES, "devices.actuator.baudrate",
             f"must be one of {', '.join(map(str, DYNAMIXEL_BAUDRATES))}")
    _require(0.001 <= act.spool_radius_m <= 0.1, "devices.actuator.spool_radius_m",
             "must be in [0.001, 0.1] m")
    if act.directions is not None:
        _require(np.array(act.directions).shape == (sections, tendons)
                 and all(v in (-1, 1) for row in act.directions for v in row),
                 "devices.actuator.directions", "needs one +1 or -1 per servo, shaped as ids")
    _require(0.02 <= act.watchdog_s <= 2.5, "devices.actuator.watchdog_s",
             "must be in [0.02, 2.5] s (the servos count it in units of 20 ms)")
    _require(0 <= act.profile_velocity <= 32767, "devices.actuator.profile_velocity",
             "must be in [0, 32767]")
    _require(0.02 <= act.error_poll_s <= 0.5, "devices.actuator.error_poll_s",
             "must be in [0.02, 0.5] s (at least twice a second)")
    if act.latency_timer_ms is not None:
        _require(0 <= act.latency_timer_ms <= 255, "devices.actuator.latency_timer_ms",
                 "must be in [0, 255] ms (an FTDI's range)")
    _require(1 <= act.missed_replies_limit <= 30, "devices.actuator.missed_replies_limit",
             "must be between 1 and 30")


def _validate_twin(t: TwinDeviceConfig) -> None:
    _require(0 <= t.latency_timer_ms <= 255, "devices.twin.latency_timer_ms",
             "must be in [0, 255] ms (an FTDI's range)")
    _require(0 <= t.return_delay_us <= 508, "devices.twin.return_delay_us",
             "must be in [0, 508] us (the servos count it in units of 2 us)")
    _require(0 <= t.garble_rate <= 0.01, "devices.twin.garble_rate",
             "must be in [0, 0.01] (per reply byte)")
    _require(0 <= t.loss_rate <= 0.5, "devices.twin.loss_rate", "must be in [0, 0.5] (per reply)")
    _require(0 <= t.seed < 2**31, "devices.twin.seed", "must be in [0, 2^31)")
    if t.power_cut_at_s is not None:
        _require(0 <= t.power_cut_at_s <= 86400, "devices.twin.power_cut_at_s",
                 "must be in [0, 86400] s after the start")
    _require(0 < t.power_cut_for_s <= 600, "devices.twin.power_cut_for_s",
             "must be in (0, 600] s")
