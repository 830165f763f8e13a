"""What the controller and the reference-shape solver know about the robot and the camera that
sees it: the *model* (nominal tendon radius, the calibrated camera pose, the camera's
intrinsics). The simulated world is built from the same configuration but deliberately differs
from it."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.camera_model import Intrinsics, features_from_points, transform_points
from core.pcc import feature_points, tip_positions
from core.rotations import invert_transform
from core.servo_law import TendonLimits
from core.tendons import bend_from_lengths


@dataclass(frozen=True)
class RobotModel:
    sections: int
    tendon_radius_m: float
    length_min_m: float
    length_max_m: float
    marker_offset_m: np.ndarray      # (3,) marker centre in each tip frame (m)
    intrinsics: Intrinsics
    cam_T_base: np.ndarray           # 4x4: base coordinates -> camera coordinates
    body_radius_m: float = 0.025
    max_tendon_speed_mps: float = 0.02
    base_T_cam: np.ndarray = field(init=False, repr=False)   # 4x4: camera -> base

    def __post_init__(self):
        object.__setattr__(self, "marker_offset_m", np.asarray(self.marker_offset_m, float))
        object.__setattr__(self, "base_T_cam", invert_transform(self.cam_T_base))

    @property
    def cam_R_base(self) -> np.ndarray:
        return self.cam_T_base[:3, :3]

    @property
    def limits(self) -> TendonLimits:
        return TendonLimits(self.length_min_m, self.length_max_m, self.max_tendon_speed_mps)

    def retracted_lengths(self) -> np.ndarray:
        return np.full((self.sections, 3), self.length_min_m)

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
