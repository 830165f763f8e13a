"""Plausibility gates on the observed markers, before they reach the estimator.

A marker is rejected for the cycle (treated as not seen, and counted) when:
- its depth is outside the camera's working range (a z16 of 65535, or 1 mm);
- its id was seen twice in the image (a second tag with the robot's id);
- while the robot servoes, it moved further since its last accepted position than the robot
  can move in that time: the markers' speed is bounded by the shape Jacobian's largest
  singular value times the tendon speed limit (every tendon at the limit), plus a margin for
  the sensor's noise. Outside a run every position is accepted, so that tracking starts from
  wherever the robot is.
A marker rejected for long becomes a lost marker, which the loop faults on.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from core.camera_model import Intrinsics, points_from_features
from core.perception import Observation

DEPTH_RANGE = "depth out of range"
DUPLICATE = "duplicate id"
JUMP = "jump"
REASONS = (DEPTH_RANGE, DUPLICATE, JUMP)


def max_marker_speed_mps(shape_jacobian: np.ndarray, max_tendon_speed_mps: float) -> float:
    """A bound on any marker's speed (m/s) at a shape whose J_shape (3N, tendons) is given:
    |J l_dot| <= sigma_max(J) |l_dot|, with every tendon at the speed limit."""
    j = np.asarray(shape_jacobian, float)
    return speed_bound_mps(float(np.linalg.norm(j, 2)), j.shape[1], max_tendon_speed_mps)


def speed_bound_mps(sigma_max: float, n_tendons: int, max_tendon_speed_mps: float) -> float:
    """max_marker_speed_mps from J_shape's largest singular value, when it is known already."""
    return sigma_max * max_tendon_speed_mps * float(np.sqrt(n_tendons))


def gate_observation(obs: Observation, intrinsics: Intrinsics, *,
                     depth_range_m: tuple[float, float],
                     previous_points_m: np.ndarray | None = None,
                     max_step_m: np.ndarray | None = None) -> tuple[Observation, list]:
    """(the observation with rejected markers made not visible, the reason per section or
    None). previous_points_m (N, 3): each marker's last accepted camera-frame point (NaN:
    none); max_step_m (N,): how far each may have moved since (None: no jump gate)."""
    n = obs.features.shape[0]
    reasons: list[str | None] = [None] * n
    visible = obs.visible.copy()
    if obs.duplicated is not None:
        for k in np.flatnonzero(obs.duplicated):
            reasons[k] = DUPLICATE
    lo, hi = depth_range_m
    z = np.exp(obs.features[:, 2])
    for k in np.flatnonzero(visible):
        if not lo <= z[k] <= hi:
            reasons[k] = DEPTH_RANGE
    if previous_points_m is not None and max_step_m is not None:
        points = points_from_features(np.where(visible[:, None], obs.features, 0.0), intrinsics)
        for k in np.flatnonzero(visible):
            if reasons[k] is None and np.all(np.isfinite(previous_points_m[k])):
                if np.linalg.norm(points[k] - previous_points_m[k]) > max_step_m[k]:
                    reasons[k] = JUMP
    rejected = np.array([r is not None for r in reasons])
    if not np.any(rejected & visible):
        return obs, reasons
    visible &= ~rejected
    features = np.where(visible[:, None], obs.features, np.nan)
    return dataclasses.replace(obs, features=features, visible=visible), reasons
