"""[camera]: the camera's intrinsics, where it sees the robot's base from, how markers are
tracked."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from app.config.errors import require as _require
from app.config.markerless import MarkerlessConfig, validate_markerless

TRACKING_MODES = ("windows", "full_frame", "markerless")
MAX_WIDTH_PX, MAX_HEIGHT_PX = 3840, 2160     # 4K: beyond every RGB-D camera sold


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
    # whole frame every full_frame_every frames and whenever one is missing; "full_frame": always;
    # "markerless": no markers, each section's arc fitted to the body's depth points
    # (core.markerless_tracker).
    tracking: str = "windows"
    full_frame_every: int = 150
    markerless: MarkerlessConfig = field(default_factory=MarkerlessConfig)   # [camera.markerless]
    # Set from the calibration file, never from TOML: (base_position_m, base_wxyz) that the
    # controller uses in place of the configured ones. The simulated camera stays where the
    # configured pose and [sim] camera_*_error put it.
    calibrated_pose: tuple | None = field(default=None, metadata={"internal": True})

    def pose(self) -> tuple[list[float], list[float]]:
        """(base_position_m, base_wxyz) the controller uses: calibrated when a calibration was
        applied."""
        return self.calibrated_pose or (self.base_position_m, self.base_wxyz)



# A focal length of a pixel is a field of view of about 180 deg at any size, one of 1e5 px a
# hundredth of a degree: outside, no camera; a 1e-300 one overflowed the simulated depth.
MIN_FOCAL_PX, MAX_FOCAL_PX = 1.0, 1e5


def validate_camera(c: CameraConfig) -> None:
    # Every frame is held several times over (the simulated camera keeps four noisy
    # backgrounds): a size beyond any RGB-D camera's would exhaust the memory, not fail later.
    _require(0 < c.width <= MAX_WIDTH_PX, "camera.width", f"must be in [1, {MAX_WIDTH_PX}] px")
    _require(0 < c.height <= MAX_HEIGHT_PX, "camera.height",
             f"must be in [1, {MAX_HEIGHT_PX}] px")
    _require(0 <= c.cx <= c.width and 0 <= c.cy <= c.height, "camera.cx",
             "the principal point (cx, cy) must lie inside the image")
    _require(MIN_FOCAL_PX <= c.fx <= MAX_FOCAL_PX, "camera.fx",
             f"must be in [{MIN_FOCAL_PX:g}, {MAX_FOCAL_PX:g}] px")
    _require(c.tracking in TRACKING_MODES, "camera.tracking",
             f"must be one of {', '.join(TRACKING_MODES)}")
    _require(1 <= c.full_frame_every <= 1000, "camera.full_frame_every", "must be in [1, 1000]")
    _require(MIN_FOCAL_PX <= c.fy <= MAX_FOCAL_PX, "camera.fy",
             f"must be in [{MIN_FOCAL_PX:g}, {MAX_FOCAL_PX:g}] px")
    validate_markerless(c.markerless)
    _require(len(c.base_position_m) == 3, "camera.base_position_m", "must have 3 numbers")
    _require(c.base_position_m[2] > 0, "camera.base_position_m",
             "the robot base must be in front of the camera (z > 0)")
    _require(len(c.base_wxyz) == 4 and np.linalg.norm(c.base_wxyz) > 1e-6, "camera.base_wxyz",
             "must be a non-zero quaternion (w, x, y, z)")
