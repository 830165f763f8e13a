"""The simulated tendon motors: length servos that follow their setpoints with a first-order lag,
under their speed limit, between the length stops, and the tendons they pull. Every simulated
plant drives its tendons through these. Two non-idealities of real drives, both off by default:

- a deadband (friction in the servo and the capstan): a motor moves only while its setpoint is
  more than deadband_m away, and stops as soon as it is within it, so it can stop short;
- backlash (play between the spool and the tendon): when a motor reverses it travels
  backlash_m before the tendon follows.
"""

from __future__ import annotations

import numpy as np


def motor_step(lengths_m: np.ndarray, setpoint_m: np.ndarray, h_s: float, time_constant_s: float,
               max_speed_mps: float, length_min_m: float, length_max_m: float,
               deadband_m: float = 0.0) -> np.ndarray:
    """Motor lengths (N, 3) after h_s seconds of following setpoint_m (N, 3)."""
    error = setpoint_m - lengths_m
    if deadband_m > 0:
        # Friction: aim at the near edge of the deadband, and not at all from inside it.
        error = np.sign(error) * np.maximum(np.abs(error) - deadband_m, 0.0)
    alpha = 1.0 - np.exp(-h_s / time_constant_s) if time_constant_s > 0 else 1.0
    cap = max_speed_mps * h_s
    return np.clip(lengths_m + np.clip(error * alpha, -cap, cap), length_min_m, length_max_m)


def play(tendon_m: np.ndarray, motor_m: np.ndarray, backlash_m: float) -> np.ndarray:
    """The backlash (play) operator: the tendon moves only when the motor pushes it from the
    edge of the gap, of width backlash_m, between them."""
    if backlash_m <= 0:
        return motor_m.copy()
    half = backlash_m / 2
    return np.clip(tendon_m, motor_m - half, motor_m + half)
