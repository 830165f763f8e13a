"""The simulated tendon motors: length servos that follow their setpoints with a first-order lag,
under their speed limit, between the length stops. Every simulated plant drives its tendons
through these."""

from __future__ import annotations

import numpy as np


def motor_step(lengths_m: np.ndarray, setpoint_m: np.ndarray, h_s: float, time_constant_s: float,
               max_speed_mps: float, length_min_m: float, length_max_m: float) -> np.ndarray:
    """Motor lengths (N, 3) after h_s seconds of following setpoint_m (N, 3)."""
    alpha = 1.0 - np.exp(-h_s / time_constant_s) if time_constant_s > 0 else 1.0
    step = (setpoint_m - lengths_m) * alpha
    cap = max_speed_mps * h_s
    return np.clip(lengths_m + np.clip(step, -cap, cap), length_min_m, length_max_m)
