"""The controller's model (core.robot_model.RobotModel) built from a configuration."""

from __future__ import annotations

from app.config import Config
from core.camera_model import Intrinsics
from core.reach import Reach
from core.robot_model import RobotModel
from core.rotations import make_transform, wxyz_to_matrix

__all__ = ["model_from_config"]


def model_from_config(cfg: Config) -> RobotModel:
    r, c = cfg.robot, cfg.camera
    position, wxyz = c.pose()
    return RobotModel(
        sections=r.sections, tendon_radius_m=r.tendon_radius_m,
        length_min_m=r.length_min_m, length_max_m=r.length_max_m,
        marker_offset_m=r.marker_offset_m,
        extra_markers=tuple((m.section - 1, tuple(m.offset_m),
                             tuple(m.offset_m if m.normal is None else m.normal))
                            for m in r.extra_markers),
        intrinsics=Intrinsics(c.width, c.height, c.fx, c.fy, c.cx, c.cy),
        cam_T_base=make_transform(wxyz_to_matrix(wxyz), position),
        body_radius_m=r.body_radius_m,
        max_tendon_speed_mps=cfg.controller.max_tendon_speed_mps,
        reach=(None if r.reach_bend_coupling is None
               else Reach(r.reach_rest_length_m, r.reach_bend_coupling,
                          r.reach_gravity_coupling_m_per_nm, r.section_mass_kg)))
