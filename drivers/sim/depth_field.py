"""The simulated depth sensor's low-frequency error field: a coarse grid of errors interpolated
to the pixels of a box exactly as cv2.resize (INTER_LINEAR) would interpolate the whole frame,
so that a frame redrawn box by box has the field of a frame drawn whole."""

from __future__ import annotations

import numpy as np


def linear_taps(n_out: int, n_in: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(i0, i1, frac) per output sample: the two source samples cv2.resize (INTER_LINEAR) blends
    for it (pixel centres aligned, edges clamped) and the weight of the second."""
    src = np.clip((np.arange(n_out) + 0.5) * (n_in / n_out) - 0.5, 0.0, n_in - 1)
    i0 = np.floor(src).astype(int)
    return i0, np.minimum(i0 + 1, n_in - 1), (src - i0).astype(np.float32)


def interpolate(values: np.ndarray, taps, start: int, stop: int) -> np.ndarray:
    """Linear interpolation along the last axis of values, at output samples start..stop.

    Gathers rather than a matrix product: numpy's BLAS hands a product this size to a worker
    thread that then spins at 100 % of a core between frames, beside the control loop."""
    i0, i1, frac = (t[start:stop] for t in taps)
    return values[..., i0] * (1.0 - frac) + values[..., i1] * frac
