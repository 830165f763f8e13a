"""A cable across the robot's body (issue 22's occluder for markerless tracking): a light, 8 mm
thick cable 2 cm in front of the body, across it at a point drawn at random, at an angle to the
backbone drawn within 30 deg of square. It hides a stretch of the body from the camera and puts
points in front of it that are not the robot, within the fit's gate."""

from __future__ import annotations

import cv2
import numpy as np

from core.camera_model import Intrinsics, project

CABLE_DIAMETER_M = 0.008
CABLE_GAP_M = 0.02


def draw_cable_across(color, depth, centres_cam, radius_m, intr: Intrinsics,
                      rng: np.random.Generator) -> list[int] | None:
    """Draw it into color (H, W, 3) and depth (H, W, m) in place, across the body whose backbone
    points are centres_cam (M, 3) in the camera frame, of radius one or (M,) m. Returns the box
    [x0, y0, x1, y1] drawn into, or None if the body is not in front of the camera."""
    c = np.asarray(centres_cam, float)
    front = np.flatnonzero(c[:, 2] > 0.05)
    if len(front) < 3:
        return None
    i = int(front[rng.integers(1, len(front) - 1)])
    radius = float(np.broadcast_to(np.asarray(radius_m, float), (len(c),))[i])
    uv = project(c[[i - 1, i, i + 1]], intr)
    tangent = uv[2] - uv[0]
    angle = np.arctan2(tangent[1], tangent[0]) + np.pi / 2 + rng.uniform(-0.5, 0.5)
    z = c[i, 2] - radius - CABLE_GAP_M
    half_px = 4 * radius * intr.fx / z
    direction = np.array([np.cos(angle), np.sin(angle)])
    a, b = uv[1] - half_px * direction, uv[1] + half_px * direction
    h, w = depth.shape
    x0, y0 = np.clip(np.floor(np.minimum(a, b) - 20).astype(int), 0, [w, h])
    x1, y1 = np.clip(np.ceil(np.maximum(a, b) + 20).astype(int), 0, [w, h])
    if x0 >= x1 or y0 >= y1:
        return None
    mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
    cv2.line(mask, tuple(int(v) for v in np.rint(a - [x0, y0])),
             tuple(int(v) for v in np.rint(b - [x0, y0])), 1,
             thickness=max(2, int(round(CABLE_DIAMETER_M * intr.fx / z))))
    region = depth[y0:y1, x0:x1]
    hit = mask.astype(bool) & (z < region)
    region[hit] = z
    color[y0:y1, x0:x1][hit] = (175, 190, 215)
    return [int(x0), int(y0), int(x1), int(y1)]
