"""The digital twin's world: the emulated bench (drivers.dynamixel.twin) whose servos the real
Dynamixel driver commands, and the simulated robot and camera that follow the servos' horns.

[devices.actuator] type = "dynamixel", port = "twin" with a simulated camera builds it
(app.devices.factory). The emulator runs in a process of its own (standing for the servos'
own processors; `[devices.twin] in_process = true`: a thread of this one); before every
cycle the scheduler's world step sets the plant's
motors where the horns are and renders the frame the cycle will read, on the wall clock.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.config import Config, ConfigError
from app.config.robot_model import model_from_config
from app.devices.sim import SimDevices, make_sim_devices
from app.devices.tendon_calibration import load_tendon_calibration
from core.robot_model import RobotModel
from drivers.dynamixel.emulator import Bench
from drivers.dynamixel.spool import SpoolCalibration
from drivers.dynamixel.twin import DynamixelTwin, PowerCut


@dataclass(frozen=True)
class TwinGripper:
    """The gripper's servo on the bench: its jaws act on the task's objects as its horn moves."""
    servo: int
    open_position: int
    closed_position: int

    def closed(self, horn_ticks: float) -> bool:
        """The jaws close on an object once the horn is past halfway."""
        return abs(horn_ticks - self.closed_position) < abs(horn_ticks - self.open_position)


@dataclass
class TwinWorld:
    bench: DynamixelTwin
    sim: SimDevices
    gripper: TwinGripper | None = None

    def step_world(self, t_s: float) -> None:
        """The scheduler's clock step: the plant's motors to the horns (and the objects' gripper
        to its servo's horn), then the frame at t_s."""
        plant = self.sim.plant
        with plant.lock:
            plant.set_setpoint(self.bench.lengths_m())
            objects = plant.objects
            if self.gripper is not None and objects is not None:
                closed = self.gripper.closed(self.bench.emulator.horn(self.gripper.servo))
                if closed != objects.gripper_closed:
                    objects.set_gripper_pose(plant.true_tip_poses()[-1])
                    objects.grip(closed)
        self.sim.step_world(t_s)

    def close(self) -> None:
        self.bench.close()


def twin_state_path(cfg: Config) -> Path:
    t = cfg.devices.twin
    if t.state:
        return Path(t.state)
    cal = Path(cfg.devices.actuator.calibration)
    return cal.with_name(cal.stem + ".twin.json")


def new_bench_spools(cfg: Config) -> SpoolCalibration:
    """How a new bench's spools wind its tendons: as the tendons calibration says (the bench
    arrives calibrated), or, with none yet, every servo at 2048 with the robot straight halfway
    between the stops (a first `calibrate tendons --length-m` there matches it)."""
    d = cfg.devices
    try:
        return load_tendon_calibration(cfg)
    except ConfigError:
        model = model_from_config(cfg)
        shape = model.lengths_shape
        directions = (np.ones(shape) if d.actuator.directions is None
                      else np.array(d.actuator.directions, float))
        return SpoolCalibration(model.straight_lengths((model.length_min_m
                                                        + model.length_max_m) / 2),
                                np.full(shape, 2048, np.int64), d.actuator.spool_radius_m,
                                directions)


def make_twin(cfg: Config, model: RobotModel, now: Callable[[], float],
              start_lengths_m: np.ndarray | None = None, objects=None) -> TwinWorld:
    """Start the bench and the world that follows it. The horns start where the bench left
    them (its state file), else at start_lengths_m (None: the new bench's straight robot)."""
    d = cfg.devices
    spools = new_bench_spools(cfg)
    t = d.twin
    ids = np.array(d.actuator.ids, int)
    start = (np.broadcast_to(spools.length_at_zero_m, ids.shape) if start_lengths_m is None
             else np.asarray(start_lengths_m, float))
    low, high = model.stops_m()
    g = d.gripper
    gripper = (TwinGripper(g.id, g.open_position, g.closed_position) if g.type == "dynamixel"
               else None)
    bench = DynamixelTwin(
        ids, spools, low, high,
        Bench(baudrate=d.actuator.baudrate, latency_timer_ms=t.latency_timer_ms,
              return_delay_us=t.return_delay_us, garble_rate=t.garble_rate,
              loss_rate=t.loss_rate, seed=t.seed),
        start, state_path=twin_state_path(cfg),
        extra=None if gripper is None else {g.id: g.open_position},
        power_cut=(None if t.power_cut_at_s is None
                   else PowerCut(t.power_cut_at_s, t.power_cut_for_s)),
        in_process=t.in_process)
    sim = make_sim_devices(cfg, model, now, bench.lengths_m(), objects, servo_driven=True)
    return TwinWorld(bench.start(), sim, gripper)
