"""The robot-shape Jacobian: tendon velocities (3N) -> velocities of every section's feature
point (3N), in the robot base frame. Analytical, block lower-triangular (paper, eq. shape-Jacobian).

Feature point k is P_k = p_k + R_k m (the tip of section k displaced by the marker offset m, fixed
in that tip's frame; m = 0 gives the paper's tip velocities). For a section j <= k with base pose
(R_b, o_b) and tip position p_j (base frame), a change dq_j of its bend coordinates moves P_k by
    dP_k = R_b [ Jp(q_j) dq_j + (A(q_j) dq_j) x (R_b^T (P_k - p_j)) ]
where Jp = dp/dq of the section tip (core.pcc.section_position_jacobian) and A the spatial angular
Jacobian (core.pcc.section_angular_jacobian). dq_j = B dl_j is linear (core.tendons).
"""

from __future__ import annotations

import numpy as np

from core.pcc import (
    chain_transforms,
    section_angular_jacobian,
)
from core.pcc_kernels import backbone_jacobians, feature_jacobian, tip_jacobian
from core.tendons import bend_from_lengths, bend_from_lengths_matrix


def feature_point_jacobian_bend(qs, marker_offset_m=(0.0, 0.0, 0.0)) -> np.ndarray:
    """d P / d q: (3N, 3N) Jacobian of the feature points w.r.t. bend coordinates;
    marker_offset_m (3,) for every section or (N, 3) one a section. Compiled
    (core.pcc_kernels.feature_jacobian: the chain rule, block by block): the control law and the
    markerless fit evaluate it every cycle, where numpy spent ~0.3 ms a call on its overhead."""
    qs = np.ascontiguousarray(np.atleast_2d(np.asarray(qs, float)))
    offsets = np.array(np.broadcast_to(np.asarray(marker_offset_m, float), (len(qs), 3)),
                       order="C")     # a writable copy: the kernel's signature
    return feature_jacobian(qs, offsets)


def tip_position_jacobian_bend(qs, poses=None) -> np.ndarray:
    """d p_tip / d q: (3, 3N), the last row block of feature_point_jacobian_bend (no offset),
    without the blocks of the other tips: the solver evaluates it at every step, so it is
    compiled (core.pcc_kernels.tip_jacobian). poses: unused, kept for callers that pass the
    chain_transforms of qs."""
    del poses
    return tip_jacobian(np.ascontiguousarray(np.atleast_2d(np.asarray(qs, float))))


def shape_jacobian(lengths_m, radius_m: float, marker_offset_m=(0.0, 0.0, 0.0)) -> np.ndarray:
    """J_shape (3N, 3N): tendon velocities (m/s, section-major) -> feature point velocities (m/s)
    in the base frame. lengths_m: (N, 3) tendon lengths."""
    lengths = np.atleast_2d(np.asarray(lengths_m, float))
    qs = bend_from_lengths(lengths, radius_m)
    n = len(qs)
    b = bend_from_lengths_matrix(radius_m)
    return feature_point_jacobian_bend(qs, marker_offset_m) @ np.kron(np.eye(n), b)


def end_effector_angular_jacobian_bend(qs) -> np.ndarray:
    """(3, 3N): spatial angular velocity of the last tip frame (base frame) per unit dq."""
    qs = np.atleast_2d(np.asarray(qs, float))
    poses = chain_transforms(qs)
    out = np.zeros((3, 3 * len(qs)))
    base_rot = np.eye(3)
    for j, q in enumerate(qs):
        out[:, 3 * j:3 * j + 3] = base_rot @ section_angular_jacobian(q)
        base_rot = poses[j, :3, :3]
    return out


def backbone_point_jacobians_bend(qs, fractions) -> tuple[np.ndarray, np.ndarray]:
    """Points along the backbone and their Jacobians w.r.t. the bend coordinates.

    fractions: per section, the arc fractions (0, 1] at which to sample. Returns points (M, 3) in
    the base frame and Jacobians (M, 3, 3N), section-major order of the samples. Compiled
    (core.pcc_kernels.backbone_jacobians): the solver's clearance and the markerless fit
    evaluate it at every step."""
    qs = np.ascontiguousarray(np.atleast_2d(np.asarray(qs, float)))
    return backbone_jacobians(qs, np.ascontiguousarray(np.asarray(fractions, float)))
