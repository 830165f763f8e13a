"""Builds the simulated robot, camera and actuator from a configuration."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from app.config import Config, ConfigError
from app.config.robot_model import motor_stops_m
from core.robot_model import RobotModel
from core.rotations import make_transform, wxyz_to_matrix
from drivers.sim.actuator import SimTendonActuator
from drivers.sim.camera import CameraTiming, SimCamera
from drivers.sim.pcc_plant import PccPlant, SimRobotParams
from drivers.sim.plant import SimPlant
from drivers.sim.render import RenderParams, SceneRenderer


@dataclass
class SimDevices:
    plant: SimPlant
    camera: SimCamera
    actuator: SimTendonActuator
    renderer: SceneRenderer

    def step_world(self, t_s: float) -> None:
        """The scheduler's clock step (app.control.thread): the camera takes the frame the
        cycle will read (rendered at its capture time), and the plant advances to t_s under the
        setpoint in force, so that neither the physics nor the render runs inside the cycle."""
        self.camera.capture(t_s)
        with self.plant.lock:
            self.plant.advance_to(t_s)


def true_cam_T_base(cfg: Config) -> np.ndarray:
    """Where the simulated camera really is: the configured pose (not a calibrated one) moved by
    [sim] camera_position_error_m (camera frame) and camera_rotation_error_deg (x-y-z angles
    applied on the left of the configured rotation)."""
    s, c = cfg.sim, cfg.camera
    err = Rotation.from_euler("xyz", s.camera_rotation_error_deg, degrees=True).as_matrix()
    return make_transform(err @ wxyz_to_matrix(c.base_wxyz),
                          np.asarray(c.base_position_m, float)
                          + np.asarray(s.camera_position_error_m, float))


# Servo-driven (the twin): the plant's motors are the emulated servos, set where their horns
# are before every step, so they have no lag, no speed limit and no deadband of their own.
SERVO_DRIVEN_MOTOR_SPEED_MPS = 10.0


def sim_robot_params(cfg: Config, model: RobotModel, servo_driven: bool = False
                     ) -> SimRobotParams:
    """The simulated robot of a configuration (drivers.sim.pcc_plant): the model's geometry,
    [sim]'s departures from it."""
    r, s = cfg.robot, cfg.sim
    low, high = motor_stops_m(r, model)
    return SimRobotParams(
        sections=r.sections, model_tendon_radius_m=r.tendon_radius_m, tendons=model.tendons,
        tendon_radius_error=s.tendon_radius_error,
        actuator_time_constant_s=0.0 if servo_driven else s.actuator_time_constant_s,
        max_tendon_speed_mps=(SERVO_DRIVEN_MOTOR_SPEED_MPS if servo_driven
                              else cfg.controller.max_tendon_speed_mps),
        length_min_m=low, length_max_m=high,
        section_length_max_m=tuple(model.length_max_m.tolist()),
        section_body_radius_m=tuple(model.body_radius_m.tolist()), gravity_sag=s.gravity_sag,
        motor_deadband_m=0.0 if servo_driven else s.motor_deadband_m,
        tendon_backlash_m=s.tendon_backlash_m,
        backbone_bending_stiffness_nm2=s.backbone_bending_stiffness_nm2,
        tendon_stiffness_n_per_m=s.tendon_stiffness_n_per_m,
        tendon_slack_m=(float(s.tendon_slack_m) if isinstance(s.tendon_slack_m, int | float)
                        else tuple(map(tuple, s.tendon_slack_m))))


def make_sim_plant(cfg: Config, model: RobotModel, start_lengths_m: np.ndarray | None = None,
                   objects=None, servo_driven: bool = False) -> SimPlant:
    """[sim] plant's plant (PCC or Cosserat) of the configuration's simulated robot."""
    params = sim_robot_params(cfg, model, servo_driven)
    if cfg.sim.plant == "cosserat":
        return _cosserat_plant(params, cfg.sim.cosserat, start_lengths_m, objects)
    return PccPlant(params, start_lengths_m, objects)


def make_sim_devices(cfg: Config, model: RobotModel, now: Callable[[], float],
                     start_lengths_m: np.ndarray | None = None, objects=None,
                     servo_driven: bool = False) -> SimDevices:
    """objects: a drivers.sim.objects.TaskObjects to render and act on (tasks), or None;
    servo_driven: the plant's motors follow servos outside it (app.devices.twin), not the
    simulated motor model."""
    r, s = cfg.robot, cfg.sim
    plant = make_sim_plant(cfg, model, start_lengths_m, objects, servo_driven)
    renderer = SceneRenderer(model.intrinsics, true_cam_T_base(cfg), r.sections,
                             RenderParams(
        body_radius_m=(float(model.body_radius_m[0]) if np.ptp(model.body_radius_m) == 0
                       else tuple(model.body_radius_m.tolist())),
        marker_size_m=r.marker_size_m,
        marker_offset_m=tuple(map(tuple, model.marker_offset_m.tolist())),
        extra_markers=model.extra_markers,
        image_noise_std=s.image_noise_std,
        depth_subpixel_std=s.depth_subpixel_std, depth_dropout=s.depth_dropout, seed=s.seed,
        depth_flying_pixels=s.depth_flying_pixels,
        marker_occlusion_rate=s.marker_occlusion_rate, draw_markers=s.draw_markers,
        body_occlusion_rate=s.body_occlusion_rate,
        **({} if objects is None else {"table_height_below_base_m": objects.params.table_z_m})))
    timing = CameraTiming(s.camera_latency_s, s.camera_jitter_s, s.camera_drop_rate, s.seed)
    return SimDevices(plant, SimCamera(plant, renderer, now, timing=timing),
                      SimTendonActuator(plant, now), renderer)


def _cosserat_plant(params, rod, start_lengths_m, objects):
    try:
        from drivers.sim.cosserat_plant import CosseratPlant  # PyElastica: only when configured
    except ImportError as exc:
        raise ConfigError(f"sim.plant: \"cosserat\" needs PyElastica ({exc}); install the "
                          "cosserat extra: pip install -e '.[cosserat]'") from exc
    return CosseratPlant(params, rod, start_lengths_m, objects)
