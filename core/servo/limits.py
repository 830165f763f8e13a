"""The 2-1/2-D shape visual-servo law (paper, eq. control-law): its pieces and the safety limits
every law goes through. The laws themselves are in core.servo.laws.

    v_cable = -gain * J_shape^+ J_img'^+ e,   e = f - f*

J_img' is block-diagonal and invertible (Z > 0), so J_img'^+ e is solved block by block.
J_shape^+ is a damped least-squares inverse whose damping rises only as the smallest singular
value falls below a threshold (Nakamura & Hanafusa / Chiaverini), so it is the exact inverse away
from singular shapes and stays bounded near them.
With this sign, de/dt = -gain e (DESIGN.md); the eye-in-hand sign would diverge.

Limits: the velocity is scaled uniformly (direction kept) to the tendon speed limit, and the next
setpoint is clipped to [length_min, length_max]. Every setpoint this returns is finite, inside
the limits, and within one period's travel at the speed limit of the previous setpoint (clipped
into the limits: the stops are physical, so a previous setpoint beyond one means the tendon is at
the stop), whatever the inputs (NaN included: it then holds).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TendonLimits:
    """The stops, one number for every tendon or an (N, T) array one a tendon (routed from
    the base, a motor's stops are the sums along its path: core.robot_model)."""

    length_min_m: float | np.ndarray = 0.08
    length_max_m: float | np.ndarray = 0.20
    max_speed_mps: float = 0.02


@dataclass(frozen=True)
class Damping:
    """DLS damping: lambda^2 = max_damping^2 (1 - (sigma_min / threshold)^2) while
    sigma_min < threshold, else 0."""

    threshold: float = 0.02
    max_damping: float = 0.02


@dataclass(frozen=True)
class ServoStep:
    setpoint_m: np.ndarray        # (N, T) next tendon length setpoint
    velocity_mps: np.ndarray      # (N, T) (setpoint - previous setpoint) / dt
    raw_velocity_mps: np.ndarray  # (N, T) the law's velocity before limits (zeros if held)
    speed_scale: float            # <= 1: uniform scaling applied for the speed limit
    at_length_limit: bool         # some tendon was clipped at a length stop
    sigma_min: float              # smallest singular value of J_shape
    held: bool                    # the inputs were not usable (non-finite): setpoint unchanged
    sigma_max: float = float("nan")   # largest singular value of J_shape (m/s per m/s)
    feature_velocity: np.ndarray | None = None   # (N, 3) feature rates the model predicts, /s


def dls_pinv(matrix: np.ndarray, damping: Damping) -> tuple[np.ndarray, float]:
    """Damped least-squares pseudo-inverse and the smallest singular value."""
    pinv, s = dls_pinv_with_singular_values(matrix, damping)
    return pinv, float(s[-1])


def dls_pinv_with_singular_values(matrix: np.ndarray, damping: Damping):
    u, s, vt = np.linalg.svd(matrix, full_matrices=False)   # wide: the end-effector law
    s_min = float(s[-1])
    lam2 = 0.0
    if s_min < damping.threshold:
        lam2 = damping.max_damping**2 * (1 - (s_min / damping.threshold) ** 2)
    return (vt.T * (s / (s**2 + lam2))) @ u.T, s


def limit_setpoint(previous_m, velocity_mps, dt_s: float, limits: TendonLimits):
    """Apply the speed and length limits to a tendon velocity.

    Returns (setpoint, scale, clipped)."""
    prev = np.clip(np.asarray(previous_m, float), limits.length_min_m, limits.length_max_m)
    vel = np.asarray(velocity_mps, float)
    peak = float(np.max(np.abs(vel))) if vel.size else 0.0
    scale = 1.0 if peak <= limits.max_speed_mps else limits.max_speed_mps / peak
    target = prev + np.clip(vel * scale, -limits.max_speed_mps, limits.max_speed_mps) * dt_s
    setpoint = np.clip(target, limits.length_min_m, limits.length_max_m)
    return setpoint, scale, bool(np.any(setpoint != target))


def held_step(previous_setpoint_m, limits: TendonLimits) -> ServoStep:
    """Hold: the previous setpoint, clipped into the limits (NaN: the retracted stop, the one
    length every tendon can take)."""
    prev = np.asarray(previous_setpoint_m, float)
    hold = np.clip(np.where(np.isnan(prev), limits.length_min_m, prev), limits.length_min_m,
                   limits.length_max_m)
    zeros = np.zeros_like(hold)
    return ServoStep(hold, zeros, zeros, 0.0, False, float("nan"), True)


def finish_step(raw_mps, previous_m, dt_s: float, limits: TendonLimits, blocks, predict,
                singular) -> ServoStep:
    """A law's raw tendon velocity (N, T) through the speed and length limits, with what the
    law predicts the features will do: predict (3N, N T) maps tendon velocities to base-frame
    point velocities (J_shape, or a law's own estimate), blocks are J_img'. singular: J_shape's
    singular values (the loop's jump gate bounds marker speed by the largest)."""
    prev = np.asarray(previous_m, float)
    if not np.all(np.isfinite(raw_mps)):
        return held_step(prev, limits)
    setpoint, scale, clipped = limit_setpoint(prev, raw_mps, dt_s, limits)
    start = np.clip(prev, limits.length_min_m, limits.length_max_m)
    velocity = (setpoint - start) / dt_s
    # What the law expects the features to do under this command: J_img' J v.
    feature_velocity = np.einsum("nij,nj->ni", blocks,
                                 (predict @ velocity.ravel()).reshape(-1, 3))
    return ServoStep(setpoint, velocity, np.asarray(raw_mps, float), scale, clipped,
                     float(singular[-1]), False, float(singular[0]), feature_velocity)
