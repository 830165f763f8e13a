"""identify's figure (PNG), drawn with OpenCV as app.runs.plot's: the predicted against the
measured tip, a panel an axis (x, y, z in the tracker's frame, mm), the training rows grey and
the held-out ones blue, on the line where they would be equal."""

from __future__ import annotations

import cv2
import numpy as np

from app.runs.plot import _nice_ticks

_FONT = cv2.FONT_HERSHEY_SIMPLEX
PANEL = 320
TRAIN_COLOR, HOLDOUT_COLOR = (150, 150, 150), (200, 110, 20)


def predicted_against_measured(train: tuple[np.ndarray, np.ndarray],
                               holdout: tuple[np.ndarray, np.ndarray] | None,
                               title: str) -> np.ndarray:
    """The figure (H, W, 3) BGR. train, holdout: (measured (R, 3), predicted (R, 3)) in m."""
    img = np.full((PANEL + 40, 3 * PANEL, 3), 255, np.uint8)
    cv2.putText(img, title, (10, 22), _FONT, 0.5, (30, 30, 30), 1, cv2.LINE_AA)
    parts = [(train, TRAIN_COLOR)] + ([] if holdout is None else [(holdout, HOLDOUT_COLOR)])
    for axis, name in enumerate("xyz"):
        values = np.concatenate([np.ravel(p[i][:, axis]) for p, _ in parts for i in (0, 1)])
        lo, hi = float(values.min()) * 1e3, float(values.max()) * 1e3
        pad = max(hi - lo, 1.0) * 0.05
        lo, hi = lo - pad, hi + pad
        x0, y0, size = axis * PANEL + 50, 40, PANEL - 70

        def px(v, lo=lo, hi=hi, x0=x0, y0=y0, size=size):
            return (x0 + (v - lo) / (hi - lo) * size, y0 + size - (v - lo) / (hi - lo) * size)

        cv2.rectangle(img, (x0, y0), (x0 + size, y0 + size), (200, 200, 200), 1)
        for tick in _nice_ticks(lo, hi, 4):
            tx, ty = px(tick)
            label = f"{tick + 0.0:g}"          # not "-0"
            cv2.putText(img, label, (int(tx) - 12, y0 + size + 14), _FONT, 0.33,
                        (90, 90, 90), 1, cv2.LINE_AA)
            cv2.putText(img, label, (x0 - 44, int(ty) + 4), _FONT, 0.33, (90, 90, 90), 1,
                        cv2.LINE_AA)
        a, b = px(lo), px(hi)
        cv2.line(img, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])), (60, 180, 60), 1)
        for (measured, predicted), color in parts:
            for m, p in zip(measured[:, axis] * 1e3, predicted[:, axis] * 1e3, strict=True):
                cx, cy = px(m)
                _, py = px(p)
                cv2.circle(img, (int(cx), int(py)), 2, color, -1, cv2.LINE_AA)
        cv2.putText(img, f"{name}: predicted (up) against measured (mm)", (x0 - 40, y0 - 6),
                    _FONT, 0.38, (30, 30, 30), 1, cv2.LINE_AA)
    return img
