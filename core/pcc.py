"""Piecewise-constant-curvature (PCC) kinematics of an N-section continuum robot.

A section is an arc {s, kappa, phi}: arc length s (m), curvature kappa (1/m), bending direction
phi (rad, about the section's base z axis, from its base x axis). theta = kappa * s.

phi is undefined on a straight section, so the code works in *bend coordinates*
q = (s, wx, wy) with (wx, wy) = theta * (cos phi, sin phi). The tip pose is smooth (analytic) in q,
and q is linear in the tendon lengths (see core.tendons), which is what makes the shape Jacobian
exact everywhere, straight sections included.

In bend coordinates (theta = |w|):
    tip position  p = s * [wx f1(theta), wy f1(theta), f0(theta)]
                  f1 = (1 - cos theta) / theta^2,  f0 = sin theta / theta
    tip rotation  R = Rz(phi) Ry(theta) Rz(-phi) = exp([omega]x),  omega = (-wy, wx, 0)
Frames are chained twist-free: section k's base frame is section k-1's tip frame.
"""

from __future__ import annotations

import math

import numpy as np

from core.pcc_kernels import chain_poses
from core.rotations import rotvec_to_matrix, skew

# Below this bending angle (rad) the closed forms lose digits to cancellation (g1 keeps only
# ~1e-11 relative at 0.1), so Taylor series to theta^6 are used; their truncation error there is
# below 1e-14.
_SMALL_THETA = 0.1


def _series_or(theta: np.ndarray, closed, series) -> np.ndarray:
    small = theta < _SMALL_THETA
    safe = np.where(small, 1.0, theta)
    return np.where(small, series(theta), closed(safe))


def f0(theta):
    """sin(theta)/theta."""
    theta = np.asarray(theta, float)
    return _series_or(theta, lambda t: np.sin(t) / t,
                      lambda t: 1 - t**2 / 6 + t**4 / 120 - t**6 / 5040)


def f1(theta):
    """(1 - cos theta)/theta^2."""
    theta = np.asarray(theta, float)
    return _series_or(theta, lambda t: (1 - np.cos(t)) / t**2,
                      lambda t: 0.5 - t**2 / 24 + t**4 / 720 - t**6 / 40320)


def f2(theta):
    """(theta - sin theta)/theta^3 (third coefficient of the SO(3) left Jacobian)."""
    theta = np.asarray(theta, float)
    return _series_or(theta, lambda t: (t - np.sin(t)) / t**3,
                      lambda t: 1 / 6 - t**2 / 120 + t**4 / 5040 - t**6 / 362880)


def g0(theta):
    """f0'(theta)/theta = (theta cos theta - sin theta)/theta^3."""
    theta = np.asarray(theta, float)
    return _series_or(theta, lambda t: (t * np.cos(t) - np.sin(t)) / t**3,
                      lambda t: -1 / 3 + t**2 / 30 - t**4 / 840 + t**6 / 45360)


def g1(theta):
    """f1'(theta)/theta = (theta sin theta - 2 (1 - cos theta))/theta^4."""
    theta = np.asarray(theta, float)
    return _series_or(theta, lambda t: (t * np.sin(t) - 2 * (1 - np.cos(t))) / t**4,
                      lambda t: -1 / 12 + t**2 / 180 - t**4 / 6720 + t**6 / 453600)


def scalar_coefficients(theta: float) -> tuple[float, float, float, float, float]:
    """(f0, f1, f2, g0, g1) at one angle, as Python floats.

    The control loop and the solver evaluate single sections thousands of times; the array
    versions above cost ~20 us a call in numpy overhead, these ~1 us."""
    if theta < _SMALL_THETA:
        t2 = theta * theta
        t4 = t2 * t2
        t6 = t4 * t2
        return (1 - t2 / 6 + t4 / 120 - t6 / 5040,
                0.5 - t2 / 24 + t4 / 720 - t6 / 40320,
                1 / 6 - t2 / 120 + t4 / 5040 - t6 / 362880,
                -1 / 3 + t2 / 30 - t4 / 840 + t6 / 45360,
                -1 / 12 + t2 / 180 - t4 / 6720 + t6 / 453600)
    s, c = math.sin(theta), math.cos(theta)
    t2 = theta * theta
    return (s / theta, (1 - c) / t2, (theta - s) / (t2 * theta), (theta * c - s) / (t2 * theta),
            (theta * s - 2 * (1 - c)) / (t2 * t2))


# ---------------------------------------------------------------- arc <-> bend coordinates


def bend_from_arc(length_m, curvature_per_m, direction_rad) -> np.ndarray:
    """(s, kappa, phi) -> q = (s, wx, wy). Broadcasts; returns shape (..., 3)."""
    s = np.asarray(length_m, float)
    theta = np.asarray(curvature_per_m, float) * s
    phi = np.asarray(direction_rad, float)
    return np.stack(np.broadcast_arrays(s, theta * np.cos(phi), theta * np.sin(phi)), axis=-1)


def arc_from_bend(q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q (..., 3) -> (s, kappa, phi). phi = 0 on a straight section."""
    q = np.asarray(q, float)
    s, wx, wy = q[..., 0], q[..., 1], q[..., 2]
    theta = np.hypot(wx, wy)
    kappa = np.divide(theta, s, out=np.zeros_like(theta), where=s > 0)
    phi = np.where(theta > 0, np.arctan2(wy, wx), 0.0)
    return s, kappa, phi


# ---------------------------------------------------------------- one section


def section_tip_position(q) -> np.ndarray:
    """Tip position (m) in the section base frame, q (..., 3) -> (..., 3)."""
    q = np.asarray(q, float)
    s, wx, wy = q[..., 0], q[..., 1], q[..., 2]
    theta = np.hypot(wx, wy)
    a = f1(theta)
    return np.stack([s * wx * a, s * wy * a, s * f0(theta)], axis=-1)


def section_rotation_vector(q) -> np.ndarray:
    """Rotation vector omega = (-wy, wx, 0) of the tip frame, (..., 3)."""
    q = np.asarray(q, float)
    return np.stack([-q[..., 2], q[..., 1], np.zeros_like(q[..., 0])], axis=-1)


def section_transform(q) -> np.ndarray:
    """4x4 homogeneous transform base_T_tip of one section (maps tip coords to base coords).

    Rodrigues' formula R = I + f0 [omega]x + f1 [omega]x^2 written out here rather than
    scipy's Rotation: it shares the series-accurate coefficients with the Jacobians and is ~10x
    faster for one rotation (scipy's batched form is used where arrays of frames are built)."""
    s, wx, wy = float(q[0]), float(q[1]), float(q[2])
    a0, a1 = scalar_coefficients(math.hypot(wx, wy))[:2]
    # omega = (-wy, wx, 0): [omega]x^2 = omega omega^T - theta^2 I
    return np.array([
        [1 - a1 * wx * wx, -a1 * wx * wy, a0 * wx, s * wx * a1],
        [-a1 * wx * wy, 1 - a1 * wy * wy, a0 * wy, s * wy * a1],
        [-a0 * wx, -a0 * wy, 1 - a1 * (wx * wx + wy * wy), s * a0],
        [0.0, 0.0, 0.0, 1.0],
    ])


def section_position_jacobian(q) -> np.ndarray:
    """d p / d q (3x3) of the tip position in the section base frame."""
    s, wx, wy = float(q[0]), float(q[1]), float(q[2])
    a0, a1, _, c, b = scalar_coefficients(math.hypot(wx, wy))
    return np.array([
        [wx * a1, s * (a1 + wx * wx * b), s * wx * wy * b],
        [wy * a1, s * wx * wy * b, s * (a1 + wy * wy * b)],
        [a0, s * wx * c, s * wy * c],
    ])


def section_position_jacobians(q) -> np.ndarray:
    """section_position_jacobian for many sections at once: (M, 3) -> (M, 3, 3)."""
    q = np.asarray(q, float)
    s, wx, wy = q[:, 0], q[:, 1], q[:, 2]
    theta = np.hypot(wx, wy)
    a1, b, c = f1(theta), g1(theta), g0(theta)
    out = np.empty((len(q), 3, 3))
    out[:, 0] = np.stack([wx * a1, s * (a1 + wx * wx * b), s * wx * wy * b], axis=1)
    out[:, 1] = np.stack([wy * a1, s * wx * wy * b, s * (a1 + wy * wy * b)], axis=1)
    out[:, 2] = np.stack([f0(theta), s * wx * c, s * wy * c], axis=1)
    return out


def so3_left_jacobian(omega) -> np.ndarray:
    """Left Jacobian of SO(3): exp([omega + d]x) = exp([J_l d]x) exp([omega]x) to first order."""
    omega = np.asarray(omega, float)
    _, a1, a2, _, _ = scalar_coefficients(math.sqrt(float(omega @ omega)))
    k = skew(omega)
    return np.eye(3) + a1 * k + a2 * (k @ k)


# d omega / d q: omega = (-wy, wx, 0), q = (s, wx, wy).
_DOMEGA_DQ = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]])


def section_angular_jacobian(q) -> np.ndarray:
    """3x3 matrix A with  dR/dq_m = [A[:, m]]x R  (spatial angular velocity per unit dq, in the
    section base frame)."""
    return so3_left_jacobian(section_rotation_vector(q)) @ _DOMEGA_DQ


# ---------------------------------------------------------------- chains


def chain_transforms(qs) -> np.ndarray:
    """Pose of every section tip in the robot base frame: qs (N, 3) -> base_T_tip (N, 4, 4).
    Compiled (core.pcc_kernels.chain_poses: section_transform's formulas, chained): the solver
    and the loop call it at every step."""
    return chain_poses(np.ascontiguousarray(np.atleast_2d(np.asarray(qs, float))))


def tip_positions(qs) -> np.ndarray:
    """Section tip positions (N, 3) in the base frame."""
    return chain_transforms(qs)[:, :3, 3]


def feature_points(qs, marker_offset_m=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Points that carry the features, (N, 3) in the base frame: each section tip displaced by
    marker_offset_m, a fixed vector in that tip's frame (the marker sits on the body surface):
    (3,) for every section or (N, 3) one a section."""
    poses = chain_transforms(qs)
    m = np.broadcast_to(np.asarray(marker_offset_m, float), (len(poses), 3))
    return poses[:, :3, 3] + np.einsum("nij,nj->ni", poses[:, :3, :3], m)


def backbone_points(qs, samples_per_section: int = 20) -> np.ndarray:
    """Points along the backbone in the base frame, (N * samples_per_section + 1, 3), base first.

    Sample j of a section is the tip of the same arc cut at fraction j / samples_per_section."""
    qs = np.atleast_2d(np.asarray(qs, float))
    frac = np.arange(1, samples_per_section + 1) / samples_per_section
    pts = [np.zeros((1, 3))]
    acc = np.eye(4)
    for q in qs:
        local = section_tip_position(q[None, :] * frac[:, None])
        pts.append(local @ acc[:3, :3].T + acc[:3, 3])
        acc = acc @ section_transform(q)
    return np.vstack(pts)


def frames_along_backbone(qs, samples_per_section: int = 20) -> np.ndarray:
    """Poses (M, 4, 4) along the backbone, base first, sampled as in backbone_points."""
    qs = np.atleast_2d(np.asarray(qs, float))
    frac = np.arange(1, samples_per_section + 1) / samples_per_section
    out = np.empty((len(qs) * samples_per_section + 1, 4, 4))
    out[0] = np.eye(4)
    acc = np.eye(4)
    for k, q in enumerate(qs):
        cut = q[None, :] * frac[:, None]
        block = out[1 + k * samples_per_section:1 + (k + 1) * samples_per_section]
        block[:] = np.eye(4)
        block[:, :3, :3] = acc[:3, :3] @ rotvec_to_matrix(section_rotation_vector(cut))
        block[:, :3, 3] = section_tip_position(cut) @ acc[:3, :3].T + acc[:3, 3]
        acc = block[-1].copy()
    return out
