"""Compiled (numba) kernels of the PCC kinematics' hot paths: points along the backbone with
their Jacobians, and the end effector's position Jacobian, in bend coordinates.

Written here rather than left to numpy because each is a few dozen operations on 3x3 blocks:
numpy spends ~1.3 ms a call on the backbone's (its per-call overhead, not arithmetic), and the
reference-shape solver evaluates it at every SLSQP step (an obstacle's clearance) and the
markerless fit ten times a frame. Compiled, a call is a few microseconds. The formulas are
core.pcc's (section_tip_position, section_position_jacobian, section_angular_jacobian) and
core.shape_jacobian's chain rule, written out per element; tests/core/test_pcc_kernels.py checks
them against those numpy functions and against finite differences.

The public kernels are given their one signature (C-contiguous float64, as core.pcc and
core.shape_jacobian pass them), so they compile, or load from numba's cache, when this module is
imported: a lazy compile on the first call took ~1 s inside the first solve with an obstacle
(the only caller of backbone_jacobians there), which then ran out of its time budget.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_SMALL_THETA = 0.1     # as core.pcc: below it the Taylor series (truncation < 1e-14)


@njit(cache=True, nogil=True)
def _coefficients(theta):
    """(f0, f1, f2, g0, g1) of core.pcc at one angle."""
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


@njit(cache=True, nogil=True)
def _section(s, wx, wy, rot, tip, jp, ang):
    """One section in its base frame, into the (3, 3) / (3,) arrays given: its tip's rotation
    and position, d tip / dq (core.pcc.section_position_jacobian) and the spatial angular
    Jacobian (core.pcc.section_angular_jacobian: the SO(3) left Jacobian of omega = (-wy, wx, 0)
    times d omega / dq)."""
    a0, a1, a2, c, b = _coefficients(math.hypot(wx, wy))
    rot[0, 0] = 1 - a1 * wx * wx
    rot[0, 1] = -a1 * wx * wy
    rot[0, 2] = a0 * wx
    rot[1, 0] = -a1 * wx * wy
    rot[1, 1] = 1 - a1 * wy * wy
    rot[1, 2] = a0 * wy
    rot[2, 0] = -a0 * wx
    rot[2, 1] = -a0 * wy
    rot[2, 2] = 1 - a1 * (wx * wx + wy * wy)
    tip[0] = s * wx * a1
    tip[1] = s * wy * a1
    tip[2] = s * a0
    jp[0, 0] = wx * a1
    jp[0, 1] = s * (a1 + wx * wx * b)
    jp[0, 2] = s * wx * wy * b
    jp[1, 0] = wy * a1
    jp[1, 1] = s * wx * wy * b
    jp[1, 2] = s * (a1 + wy * wy * b)
    jp[2, 0] = a0
    jp[2, 1] = s * wx * c
    jp[2, 2] = s * wy * c
    # J_l = I + f1 K + f2 K^2 with K = [omega]x, K^2 = omega omega^T - theta^2 I; d omega / dq
    # has columns (0, e_y, -e_x): the angular Jacobian's columns are (0, J_l e_y, -J_l e_x).
    ang[0, 0] = ang[1, 0] = ang[2, 0] = 0.0
    ang[0, 1] = -a2 * wx * wy
    ang[1, 1] = 1 - a2 * wy * wy
    ang[2, 1] = -a1 * wy
    ang[0, 2] = -(1 - a2 * wx * wx)
    ang[1, 2] = a2 * wx * wy
    ang[2, 2] = a1 * wx


@njit(cache=True, nogil=True)
def _lever_block(rot_base, jp, ang, tip_j, point, out, col):
    """out[:, col:col+3] = R_j (Jp_j - [R_j^T (point - tip_j)]x A_j): how a change of section
    j's bend moves a point beyond its tip (core.shape_jacobian's chain rule)."""
    d0, d1, d2 = point[0] - tip_j[0], point[1] - tip_j[1], point[2] - tip_j[2]
    lx = rot_base[0, 0] * d0 + rot_base[1, 0] * d1 + rot_base[2, 0] * d2
    ly = rot_base[0, 1] * d0 + rot_base[1, 1] * d1 + rot_base[2, 1] * d2
    lz = rot_base[0, 2] * d0 + rot_base[1, 2] * d1 + rot_base[2, 2] * d2
    for m in range(3):
        ax, ay, az = ang[0, m], ang[1, m], ang[2, m]
        v0 = jp[0, m] - (ly * az - lz * ay)
        v1 = jp[1, m] - (lz * ax - lx * az)
        v2 = jp[2, m] - (lx * ay - ly * ax)
        for a in range(3):
            out[a, col + m] = rot_base[a, 0] * v0 + rot_base[a, 1] * v1 + rot_base[a, 2] * v2


@njit(cache=True, nogil=True)
def _chain(qs):
    """qs (N, 3): every section's base rotation (N, 3, 3) and base origin (N, 3), its tip's
    position (N, 3), all in the robot's base frame, the last tip's rotation (3, 3), and every
    section's own Jp and A (N, 3, 3) each. (Section k's tip rotation is section k+1's base.)"""
    n = qs.shape[0]
    bases_rot = np.empty((n, 3, 3))
    origins = np.empty((n, 3))
    tips = np.empty((n, 3))
    jps = np.empty((n, 3, 3))
    angs = np.empty((n, 3, 3))
    rot = np.empty((3, 3))
    tip = np.empty(3)
    rb = np.eye(3)
    ob = np.zeros(3)
    for k in range(n):
        _section(qs[k, 0], qs[k, 1], qs[k, 2], rot, tip, jps[k], angs[k])
        bases_rot[k] = rb
        origins[k] = ob
        new_rb = np.empty((3, 3))
        for a in range(3):
            tips[k, a] = ob[a] + rb[a, 0] * tip[0] + rb[a, 1] * tip[1] + rb[a, 2] * tip[2]
            for c in range(3):
                new_rb[a, c] = rb[a, 0] * rot[0, c] + rb[a, 1] * rot[1, c] + rb[a, 2] * rot[2, c]
        rb = new_rb
        ob = tips[k].copy()
    return bases_rot, origins, tips, rb, jps, angs


@njit("Tuple((float64[:, ::1], float64[:, :, ::1]))(float64[:, ::1], float64[::1])",
      cache=True, nogil=True)
def backbone_jacobians(qs, fractions):
    """qs (N, 3) bend coordinates, fractions (m,) in (0, 1]: the points (N m, 3) at those arc
    fractions of every section, section-major, in the robot's base frame (m), and their
    Jacobians (N m, 3, 3N) w.r.t. qs (core.shape_jacobian.backbone_point_jacobians_bend)."""
    n, m = qs.shape[0], fractions.shape[0]
    bases_rot, origins, tips, _, jps, angs = _chain(qs)
    points = np.empty((n * m, 3))
    jac = np.zeros((n * m, 3, 3 * n))
    rot = np.empty((3, 3))
    tip = np.empty(3)
    jp = np.empty((3, 3))
    ang = np.empty((3, 3))
    for k in range(n):
        rb, ob = bases_rot[k], origins[k]
        for i in range(m):
            f = fractions[i]
            _section(f * qs[k, 0], f * qs[k, 1], f * qs[k, 2], rot, tip, jp, ang)
            row = k * m + i
            for a in range(3):
                points[row, a] = ob[a] + rb[a, 0] * tip[0] + rb[a, 1] * tip[1] \
                    + rb[a, 2] * tip[2]
                for c in range(3):      # d p(f q) / dq = f Jp(f q), turned into the base frame
                    jac[row, a, 3 * k + c] = f * (rb[a, 0] * jp[0, c] + rb[a, 1] * jp[1, c]
                                                  + rb[a, 2] * jp[2, c])
    for j in range(n - 1):
        for row in range((j + 1) * m, n * m):
            _lever_block(bases_rot[j], jps[j], angs[j], tips[j], points[row], jac[row], 3 * j)
    return points, jac


@njit("float64[:, ::1](float64[:, ::1])", cache=True, nogil=True)
def tip_jacobian(qs):
    """qs (N, 3): d p_tip / dq (3, 3N) of the last section's tip in the robot's base frame
    (core.shape_jacobian.tip_position_jacobian_bend)."""
    n = qs.shape[0]
    bases_rot, _, tips, _, jps, angs = _chain(qs)
    jac = np.empty((3, 3 * n))
    for j in range(n):
        _lever_block(bases_rot[j], jps[j], angs[j], tips[j], tips[n - 1], jac, 3 * j)
    return jac


@njit("float64[:, :, ::1](float64[:, ::1])", cache=True, nogil=True)
def chain_poses(qs):
    """qs (N, 3): every section tip's pose base_T_tip (N, 4, 4) in the robot's base frame
    (core.pcc.chain_transforms: each section's transform chained twist-free)."""
    n = qs.shape[0]
    out = np.zeros((n, 4, 4))
    rot = np.empty((3, 3))
    tip = np.empty(3)
    jp = np.empty((3, 3))
    ang = np.empty((3, 3))
    rb = np.eye(3)
    ob = np.zeros(3)
    for k in range(n):
        _section(qs[k, 0], qs[k, 1], qs[k, 2], rot, tip, jp, ang)
        for a in range(3):
            out[k, a, 3] = ob[a] + rb[a, 0] * tip[0] + rb[a, 1] * tip[1] + rb[a, 2] * tip[2]
            for c in range(3):
                out[k, a, c] = rb[a, 0] * rot[0, c] + rb[a, 1] * rot[1, c] + rb[a, 2] * rot[2, c]
        out[k, 3, 3] = 1.0
        rb = out[k, :3, :3].copy()
        ob = out[k, :3, 3].copy()
    return out


@njit("float64[:, ::1](float64[:, ::1], float64[:, ::1])", cache=True, nogil=True)
def feature_jacobian(qs, offsets):
    """qs (N, 3), offsets (N, 3) each section's marker offset in its tip frame (m): d P / dq
    (3N, 3N) of the feature points P_k = p_k + R_k m_k in the robot's base frame
    (core.shape_jacobian.feature_point_jacobian_bend)."""
    n = qs.shape[0]
    bases_rot, _, tips, end_rot, jps, angs = _chain(qs)
    points = np.empty((n, 3))
    for k in range(n):
        tip_rot = bases_rot[k + 1] if k + 1 < n else end_rot
        for a in range(3):
            points[k, a] = tips[k, a] + tip_rot[a, 0] * offsets[k, 0] \
                + tip_rot[a, 1] * offsets[k, 1] + tip_rot[a, 2] * offsets[k, 2]
    jac = np.zeros((3 * n, 3 * n))
    for k in range(n):
        rows = jac[3 * k:3 * k + 3]
        for j in range(k + 1):
            _lever_block(bases_rot[j], jps[j], angs[j], tips[j], points[k], rows, 3 * j)
    return jac


@njit("Tuple((float64[::1], float64))(float64[::1], float64[::1], float64[::1], int64, float64)",
      cache=True, nogil=True)
def arc_to_feature_point(target, offset, q0, iterations, tol_m):
    """Newton's method for the arc (bend coordinates, (3,)) whose marker point p(q) + R(q) m is
    at target (3,) in the section's base frame, from q0; offset m (3,). Returns (q, the distance
    left in m) (core.state_estimation.bend_from_feature_point)."""
    q = q0.copy()
    rot = np.empty((3, 3))
    tip = np.empty(3)
    jp = np.empty((3, 3))
    ang = np.empty((3, 3))
    jac = np.empty((3, 3))
    diff = np.empty(3)
    rm = np.empty(3)
    residual = np.inf
    for _ in range(iterations):
        _section(q[0], q[1], q[2], rot, tip, jp, ang)
        for a in range(3):
            rm[a] = rot[a, 0] * offset[0] + rot[a, 1] * offset[1] + rot[a, 2] * offset[2]
            diff[a] = tip[a] + rm[a] - target[a]
        residual = math.sqrt(diff[0] ** 2 + diff[1] ** 2 + diff[2] ** 2)
        if residual < tol_m:
            break
        for c in range(3):       # Jp - [R m]x A: the marker point moves with the tip's turn
            ax, ay, az = ang[0, c], ang[1, c], ang[2, c]
            jac[0, c] = jp[0, c] - (rm[1] * az - rm[2] * ay)
            jac[1, c] = jp[1, c] - (rm[2] * ax - rm[0] * az)
            jac[2, c] = jp[2, c] - (rm[0] * ay - rm[1] * ax)
        # Least squares: the same step as a solve where jac is regular, and a finite one where
        # it is singular (numba's solve raises there).
        step = np.linalg.lstsq(jac, diff)[0]
        for a in range(3):
            q[a] -= step[a]
        q[0] = max(q[0], 1e-6)
    return q, residual
