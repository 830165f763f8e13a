"""The experiment figure (PNG), drawn with OpenCV: error against time, and the feature trajectories
on the last camera image with the reference features as green circles (paper, figs. 4 and 5).

Hand-written line charts because matplotlib is not among the project's dependencies and a figure
this simple does not warrant one.
"""

from __future__ import annotations

import cv2
import numpy as np

from core.camera_model import project, transform_points
from core.pcc import backbone_points

# Per-section trajectory colours (BGR), as in the paper's figures: purple, red, pink, then more.
SECTION_COLORS = [(200, 60, 140), (40, 40, 220), (180, 120, 255), (0, 160, 255), (255, 160, 0),
                  (0, 200, 200), (120, 120, 0), (80, 80, 80)]
REFERENCE_COLOR = (40, 200, 40)
ESTIMATE_COLOR = (0, 215, 255)       # the estimated PCC arcs, on the app's image
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def backbone_pixels(model, bend, samples: int = 16) -> np.ndarray:
    """The PCC backbone of a bend (core.pcc) projected into the image: (M, 2) px, the points
    behind the camera left out. model: a core.robot_model.RobotModel."""
    pts = transform_points(model.cam_T_base, backbone_points(bend, samples))
    return project(pts[pts[:, 2] > 0.01], model.intrinsics)


def _nice_ticks(lo: float, hi: float, count: int = 5) -> np.ndarray:
    span = max(hi - lo, 1e-9)
    raw = span / count
    mag = 10 ** np.floor(np.log10(raw))
    step = min((m * mag for m in (1, 2, 5, 10) if m * mag >= raw), default=raw)
    return np.arange(np.ceil(lo / step) * step, hi + 1e-9, step)


def line_chart(size, t, series: dict, title: str, ylabel: str, hlines=None) -> np.ndarray:
    """A white chart image (h, w, 3) of named series {label: (y (K,), colour BGR)}."""
    w, h = size
    img = np.full((h, w, 3), 255, np.uint8)
    left, right, top, bottom = 70, 15, 34, 45
    pw, ph = w - left - right, h - top - bottom
    t = np.asarray(t, float)
    ys = [np.asarray(y, float) for y, _ in series.values()]
    finite = np.concatenate([y[np.isfinite(y)] for y in ys] + [np.zeros(1)])
    y_hi = float(np.max(finite)) * 1.05 or 1.0
    t_lo, t_hi = float(t[0]), float(max(t[-1], t[0] + 1e-6))

    def to_px(tt, yy):
        x = left + (np.asarray(tt) - t_lo) / (t_hi - t_lo) * pw
        y = top + ph - np.asarray(yy) / y_hi * ph
        return np.stack([x, y], axis=-1)

    for yt in _nice_ticks(0, y_hi):
        (x0, y0), (x1, _) = to_px([t_lo, t_hi], [yt, yt])
        cv2.line(img, (int(x0), int(y0)), (int(x1), int(y0)), (230, 230, 230), 1)
        cv2.putText(img, f"{yt:g}", (5, int(y0) + 4), _FONT, 0.4, (60, 60, 60), 1, cv2.LINE_AA)
    for tt in _nice_ticks(t_lo, t_hi):
        (x0, y0), = to_px([tt], [0])
        cv2.line(img, (int(x0), top + ph), (int(x0), top + ph + 5), (60, 60, 60), 1)
        cv2.putText(img, f"{tt:g}", (int(x0) - 8, top + ph + 20), _FONT, 0.4, (60, 60, 60), 1,
                    cv2.LINE_AA)
    for level, label in hlines or []:
        (x0, y0), (x1, _) = to_px([t_lo, t_hi], [level, level])
        cv2.line(img, (int(x0), int(y0)), (int(x1), int(y0)), (150, 150, 150), 1, cv2.LINE_4)
        cv2.putText(img, label, (int(x1) - 120, int(y0) - 4), _FONT, 0.35, (120, 120, 120), 1,
                    cv2.LINE_AA)
    cv2.rectangle(img, (left, top), (left + pw, top + ph), (60, 60, 60), 1)
    for i, (label, (y, color)) in enumerate(series.items()):
        y = np.asarray(y, float)
        ok = np.isfinite(y)
        pts = to_px(t[ok], y[ok]).astype(np.int32)
        if len(pts) > 1:
            cv2.polylines(img, [pts], False, color, 2, cv2.LINE_AA)
        cv2.line(img, (left + pw - 150, top + 14 + 16 * i), (left + pw - 125, top + 14 + 16 * i),
                 color, 2)
        cv2.putText(img, label, (left + pw - 120, top + 18 + 16 * i), _FONT, 0.4, (30, 30, 30), 1,
                    cv2.LINE_AA)
    cv2.putText(img, title, (left, 22), _FONT, 0.55, (20, 20, 20), 1, cv2.LINE_AA)
    cv2.putText(img, "time (s)", (left + pw // 2 - 25, h - 8), _FONT, 0.45, (40, 40, 40), 1,
                cv2.LINE_AA)
    cv2.putText(img, ylabel, (5, top - 8), _FONT, 0.4, (40, 40, 40), 1, cv2.LINE_AA)
    return img


def draw_trajectories(image_bgr, features, reference) -> np.ndarray:
    """Feature trajectories (K, N, 3) on a copy of the image; reference (N, 3) as green circles."""
    img = image_bgr.copy()
    f = np.asarray(features, float)
    for k in range(f.shape[1]):
        uv = f[:, k, :2]
        uv = uv[np.all(np.isfinite(uv), axis=1)]
        color = SECTION_COLORS[k % len(SECTION_COLORS)]
        if len(uv) > 1:
            cv2.polylines(img, [np.round(uv).astype(np.int32)], False, color, 2, cv2.LINE_AA)
        if len(uv):
            cv2.circle(img, tuple(np.round(uv[-1]).astype(int)), 4, color, -1, cv2.LINE_AA)
    for u, v, _ in np.asarray(reference, float):
        cv2.circle(img, (int(round(u)), int(round(v))), 11, REFERENCE_COLOR, 2, cv2.LINE_AA)
    return img


def experiment_figure(t, norms: dict, features, reference, last_image_bgr,
                      title: str) -> np.ndarray:
    """The whole figure: charts on the left, the annotated last image on the right."""
    h, w = last_image_bgr.shape[:2]
    chart_w = max(560, w // 2)
    e0 = float(norms["config_px"][0]) if len(norms["config_px"]) else 0.0
    top = line_chart((chart_w, h // 2), t, {
        "all sections (px)": (norms["config_px"], (40, 40, 40)),
        "end effector (px)": (norms["task_px"], (200, 60, 140)),
    }, "image error", "px", hlines=[(0.05 * e0, "5 % of initial"), (0.10 * e0, "10 %")])
    bottom = line_chart((chart_w, h - h // 2), t, {
        "all sections (mm)": (norms["config_mm"], (40, 40, 40)),
        "end effector (mm)": (norms["task_mm"], (40, 40, 220)),
    }, "depth error", "mm")
    right = draw_trajectories(last_image_bgr, features, reference)
    # A white halo of thin copies one pixel around: a thicker stroke would not do, because
    # OpenCV widens each glyph's advance with the thickness and the two texts would drift apart.
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            cv2.putText(right, title, (12 + dx, h - 14 + dy), _FONT, 0.6, (255, 255, 255), 1,
                        cv2.LINE_AA)
    cv2.putText(right, title, (12, h - 14), _FONT, 0.6, (20, 20, 20), 1, cv2.LINE_AA)
    return np.hstack([np.vstack([top, bottom]), right])
