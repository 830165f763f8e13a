"""Pinhole camera model and the 2-1/2-D features f = [u, v, log Z] of points.

Camera frame: OpenCV convention (x right, y down, z forward). Pixels (u, v) with the principal
point at (cx, cy). Z in metres along the optical axis (what a depth camera reports).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Intrinsics:
    """Colour-stream intrinsics (pixels). Default: a RealSense D435i colour stream at 1280x720."""

    width: int = 1280
    height: int = 720
    fx: float = 910.0
    fy: float = 910.0
    cx: float = 640.0
    cy: float = 360.0

    @property
    def matrix(self) -> np.ndarray:
        """3x3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def contains(self, uv) -> np.ndarray:
        """True where pixel (..., 2) lies inside the image."""
        uv = np.asarray(uv, float)
        return ((uv[..., 0] >= 0) & (uv[..., 0] <= self.width - 1)
                & (uv[..., 1] >= 0) & (uv[..., 1] <= self.height - 1))


def project(points_cam, intr: Intrinsics) -> np.ndarray:
    """Camera-frame points (..., 3) -> pixels (..., 2)."""
    p = np.asarray(points_cam, float)
    z = p[..., 2]
    return np.stack([intr.fx * p[..., 0] / z + intr.cx, intr.fy * p[..., 1] / z + intr.cy], axis=-1)


def deproject(uv, depth_m, intr: Intrinsics) -> np.ndarray:
    """Pixels (..., 2) with depth Z (...) -> camera-frame points (..., 3)."""
    uv = np.asarray(uv, float)
    z = np.asarray(depth_m, float)
    return np.stack([(uv[..., 0] - intr.cx) * z / intr.fx, (uv[..., 1] - intr.cy) * z / intr.fy, z],
                    axis=-1)


def features_from_points(points_cam, intr: Intrinsics) -> np.ndarray:
    """Camera-frame points (N, 3) -> features (N, 3) rows [u, v, log Z]."""
    p = np.asarray(points_cam, float)
    return np.concatenate([project(p, intr), np.log(p[..., 2:3])], axis=-1)


def points_from_features(features, intr: Intrinsics) -> np.ndarray:
    """Features (N, 3) rows [u, v, log Z] -> camera-frame points (N, 3)."""
    f = np.asarray(features, float)
    return deproject(f[..., :2], np.exp(f[..., 2]), intr)


def transform_points(a_T_b, points_b) -> np.ndarray:
    """Apply a 4x4 transform to points (..., 3) given in frame b; returns them in frame a."""
    p = np.asarray(points_b, float)
    return p @ a_T_b[:3, :3].T + a_T_b[:3, 3]
