"""The controller's model (core.robot_model.RobotModel) built from a configuration."""

from __future__ import annotations

import numpy as np

from app.config import Config
from app.config.controller import MAX_TENDON_SPEED_MPS
from app.config.robot import RobotConfig
from core.camera_model import Intrinsics
from core.reach import Reach
from core.robot_model import RobotModel
from core.rotations import make_transform, wxyz_to_matrix

__all__ = ["model_from_config", "motor_stops_m", "robot_geometry"]

# The camera robot_geometry's model carries: the robot's geometry needs none.
_NO_CAMERA = Intrinsics(2, 2, 1.0, 1.0, 1.0, 1.0)


def robot_geometry(r: RobotConfig) -> RobotModel:
    """The model of a [robot] table alone (its tendon map, stops and sections), for checks
    made before the camera is known; its camera is a placeholder."""
    return _model(r, _NO_CAMERA, np.eye(4), MAX_TENDON_SPEED_MPS)


def motor_stops_m(r: RobotConfig, model: RobotModel):
    """(low, high): the motors' length stops as the plants and the actuator take them, one
    number each for a robot of [robot]'s one geometry (the paper's), else each motor's own
    (N, T) (routed from the base, the sums of the sections' ranges along its path)."""
    return (r.length_min_m, r.length_max_m) if r.is_uniform else model.stops_m()


def model_from_config(cfg: Config) -> RobotModel:
    """The controller's model; a file `identify` fitted to a robot of fixed-length sections
    gives it the statics it identified too ([identified] stiffness ratios: the shape Jacobian
    of tendons that stretch, core.tendon_routing.TendonRouting.response)."""
    c = cfg.camera
    position, wxyz = c.pose()
    ident = cfg.identified
    stiffness = None if ident is None or ident.bending_stiffness_ratio is None else (
        tuple(ident.bending_stiffness_ratio), ident.tendon_stiffness_ratio)
    return _model(cfg.robot, Intrinsics(c.width, c.height, c.fx, c.fy, c.cx, c.cy),
                  make_transform(wxyz_to_matrix(wxyz), position),
                  cfg.controller.max_tendon_speed_mps, stiffness)


def _model(r: RobotConfig, intrinsics: Intrinsics, cam_T_base, max_tendon_speed_mps: float,
           stiffness_ratios=None) -> RobotModel:
    low, high = r.length_ranges_m()
    fixed = r.inextensible_lengths_m()
    return RobotModel(
        stiffness_ratios=None if fixed is None else stiffness_ratios,
        sections=r.sections, tendon_radius_m=r.values("tendon_radius_m"),
        length_min_m=low, length_max_m=high,
        fixed_lengths_m=None if fixed is None else tuple(fixed),
        pretension_m=0.0 if fixed is None else r.pretension_m,
        marker_offset_m=r.values("marker_offset_m"),
        tendon_angles_deg=tuple(tuple(a) for a in r.tendon_angles()), routing=r.routing,
        extra_markers=tuple((m.section - 1, tuple(m.offset_m),
                             tuple(m.offset_m if m.normal is None else m.normal))
                            for m in r.extra_markers),
        intrinsics=intrinsics, cam_T_base=cam_T_base,
        body_radius_m=r.values("body_radius_m"),
        max_tendon_speed_mps=max_tendon_speed_mps,
        reach=(None if r.reach_bend_coupling is None
               else Reach(r.reach_rest_length_m, r.reach_bend_coupling,
                          r.reach_gravity_coupling_m_per_nm, r.section_mass_kg)))
