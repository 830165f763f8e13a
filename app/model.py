"""What the controller knows about the robot and the camera, assembled from the configuration.

This is the *model*: nominal tendon radius, calibrated camera pose and intrinsics. The simulated
world (drivers.sim_world) is built from the same config but deliberately differs from it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.config import Config
from core.camera_model import Intrinsics, features_from_points, transform_points
from core.pcc import feature_points, tip_positions
from core.robot_geometry import RobotGeometry
from core.rotations import invert_transform, make_transform, wxyz_to_matrix
from core.servo_law import TendonLimits
from core.tendons import bend_from_lengths


@dataclass(frozen=True)
class RobotModel:
    sections: int
    tendon_radius_m: float
    marker_offset_m: np.ndarray      # (3,) in each tip frame
    limits: TendonLimits
    intrinsics: Intrinsics
    cam_T_base: np.ndarray           # 4x4: base coordinates -> camera coordinates
    base_T_cam: np.ndarray           # 4x4: camera coordinates -> base coordinates
    body_radius_m: float = 0.025

    @property
    def cam_R_base(self) -> np.ndarray:
        return self.cam_T_base[:3, :3]

    def geometry(self) -> RobotGeometry:
        """What the reference-shape solver needs to know."""
        return RobotGeometry(self.sections, self.tendon_radius_m, self.limits.length_min_m,
                             self.limits.length_max_m, tuple(self.marker_offset_m),
                             self.intrinsics, self.cam_T_base, self.body_radius_m)

    def retracted_lengths(self) -> np.ndarray:
        return np.full((self.sections, 3), self.limits.length_min_m)

    # -- predictions by the model (used for reference features and overlays)

    def feature_points_camera(self, lengths_m) -> np.ndarray:
        """Marker points (N, 3) in the camera frame for tendon lengths (N, 3), by the model."""
        qs = bend_from_lengths(np.asarray(lengths_m, float), self.tendon_radius_m)
        return transform_points(self.cam_T_base, feature_points(qs, self.marker_offset_m))

    def features_of_lengths(self, lengths_m) -> np.ndarray:
        """Predicted features [u, v, log Z] (N, 3) of a shape given by tendon lengths."""
        return features_from_points(self.feature_points_camera(lengths_m), self.intrinsics)

    def tips_camera(self, lengths_m) -> np.ndarray:
        """Backbone tip points (N, 3) in the camera frame, by the model."""
        qs = bend_from_lengths(np.asarray(lengths_m, float), self.tendon_radius_m)
        return transform_points(self.cam_T_base, tip_positions(qs))


def model_from_config(cfg: Config) -> RobotModel:
    r, c = cfg.robot, cfg.camera
    position, wxyz = c.pose()
    cam_T_base = make_transform(wxyz_to_matrix(wxyz), position)
    return RobotModel(
        sections=r.sections,
        tendon_radius_m=r.tendon_radius_m,
        marker_offset_m=np.array(r.marker_offset_m, float),
        limits=TendonLimits(r.length_min_m, r.length_max_m, cfg.controller.max_tendon_speed_mps),
        intrinsics=Intrinsics(c.width, c.height, c.fx, c.fy, c.cx, c.cy),
        cam_T_base=cam_T_base,
        base_T_cam=invert_transform(cam_T_base),
        body_radius_m=r.body_radius_m,
    )
