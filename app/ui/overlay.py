"""What the operator sees drawn on the camera image: detected markers with their ids, the
estimated PCC arcs projected into the image, the feature trajectories of the current run, the
reference features as green circles (as in the paper's figures), and the goal; and the same
overlay drawn back from a recording's /markers annotations (draw_annotations, for review)."""

from __future__ import annotations

import cv2
import numpy as np

from app.runs.plot import ESTIMATE_COLOR, REFERENCE_COLOR, SECTION_COLORS, backbone_pixels
from core.robot_model import RobotModel

_FONT = cv2.FONT_HERSHEY_SIMPLEX


def draw_overlay(image_bgr, model: RobotModel, *, corners=None, estimated_bend=None,
                 trajectories=None, reference=None, goal_pixel=None, preview_bend=None,
                 scale: float = 1.0):
    """The overlaid image, resized by `scale` first (streaming a smaller image costs less on
    both ends); every pixel coordinate is scaled to match."""
    img = _scaled(image_bgr, scale)
    if preview_bend is not None:
        _polyline(img, model, preview_bend, (120, 220, 120), 1, scale)
    if estimated_bend is not None:
        _polyline(img, model, estimated_bend, ESTIMATE_COLOR, 2, scale)
    if trajectories is not None and len(trajectories) > 1:
        f = np.asarray(trajectories, float)
        for k in range(f.shape[1]):
            uv = f[:, k, :2] * scale
            uv = uv[np.all(np.isfinite(uv), axis=1)]
            if len(uv) > 1:
                cv2.polylines(img, [np.round(uv).astype(np.int32)], False,
                              SECTION_COLORS[k % len(SECTION_COLORS)], 2, cv2.LINE_AA)
    if corners is not None:
        for k, quad in enumerate(np.asarray(corners, float)):
            if not np.all(np.isfinite(quad)):
                continue
            pts = np.round(quad * scale).astype(np.int32)
            cv2.polylines(img, [pts], True, SECTION_COLORS[k % len(SECTION_COLORS)], 2,
                          cv2.LINE_AA)
            _label(img, f"id {k}", pts[:, 0].max() + 6, pts[:, 1].min() + 12)
    if reference is not None:
        for u, v, _ in np.asarray(reference, float) * [scale, scale, 1.0]:
            cv2.circle(img, (int(round(u)), int(round(v))), max(4, round(11 * scale)),
                       REFERENCE_COLOR, 2, cv2.LINE_AA)
    if goal_pixel is not None:
        u, v = (int(round(c * scale)) for c in goal_pixel)
        cv2.drawMarker(img, (u, v), (255, 60, 255), cv2.MARKER_CROSS, 22, 2, cv2.LINE_AA)
    return img


def draw_annotations(image_bgr, overlay, scale: float = 1.0):
    """A recorded cycle's overlay (app.runs.recorded_run.Overlay: what run.mcap's /markers
    holds) drawn on its image, resized by `scale` first as draw_overlay does."""
    img = _scaled(image_bgr, scale)
    for points, closed, rgb, thickness in overlay.lines:
        pts = points[np.all(np.isfinite(points), axis=1)] * scale
        if len(pts) > 1:
            cv2.polylines(img, [np.round(pts).astype(np.int32)], closed, rgb[::-1],
                          max(1, round(thickness)), cv2.LINE_AA)
    for centre, diameter, rgb in overlay.circles:
        u, v = np.round(centre * scale).astype(int)
        cv2.circle(img, (int(u), int(v)), max(4, round(diameter / 2 * scale)), rgb[::-1], 2,
                   cv2.LINE_AA)
    for position, text in overlay.texts:
        _label(img, text, position[0] * scale, position[1] * scale + 12)
    return img


def _scaled(image_bgr, scale: float):
    if scale == 1.0:
        return image_bgr.copy()
    h, w = image_bgr.shape[:2]
    return cv2.resize(image_bgr, (round(w * scale), round(h * scale)),
                      interpolation=cv2.INTER_AREA)


def _label(img, text: str, x: float, y: float) -> None:
    """White text with a dark outline, legible on any background."""
    for color, thickness in (((255, 255, 255), 3), ((30, 30, 30), 1)):
        cv2.putText(img, text, (int(x), int(y)), _FONT, 0.5, color, thickness, cv2.LINE_AA)


def _polyline(img, model: RobotModel, bend, color, thickness, scale):
    uv = backbone_pixels(model, bend) * scale
    if len(uv) > 1:
        cv2.polylines(img, [np.round(uv).astype(np.int32)], False, color, thickness, cv2.LINE_AA)
