"""What the kinematic tools need to know about the robot and the camera that sees it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.camera_model import Intrinsics
from core.rotations import invert_transform


@dataclass(frozen=True)
class RobotGeometry:
    sections: int
    tendon_radius_m: float
    length_min_m: float
    length_max_m: float
    marker_offset_m: tuple          # marker centre in each tip frame (m)
    intrinsics: Intrinsics
    cam_T_base: np.ndarray          # 4x4: base coordinates -> camera coordinates
    body_radius_m: float = 0.025

    @property
    def base_T_cam(self) -> np.ndarray:
        return invert_transform(self.cam_T_base)
