"""The paper's Prismatic-Universal-Prismatic (PUP) model: a second, independent forward kinematics.

Each section is five virtual joints read from the paper's D-H table in Craig's (modified)
convention, T_i = Rx(alpha_i) Tx(a_i) Rz(theta_i) Tz(d_i):
    link  a  alpha   d    theta
     1    0   0      0    q1 = phi
     2    0   0      q2   0          q2 = a = tan(theta/2) / kappa
     3    0  -pi/2   0    q3 = theta
     4    0   pi/2   q4   0          q4 = a
     5    0   0      0    q5 = -phi
which composes to Rz(phi) Tz(a) Ry(theta) Tz(a) Rz(-phi). (In the standard D-H convention the same
table does not bend at all; the modified reading is the one that reproduces the arc.)
a -> s/2 on a straight section and blows up as theta -> pi.
"""

from __future__ import annotations

import numpy as np

PUP_DH_TABLE = (  # (a, alpha) per link; the joint variable is theta (revolute) or d (prismatic)
    (0.0, 0.0, "revolute"),
    (0.0, 0.0, "prismatic"),
    (0.0, -np.pi / 2, "revolute"),
    (0.0, np.pi / 2, "prismatic"),
    (0.0, 0.0, "revolute"),
)


def modified_dh_transform(a: float, alpha: float, d: float, theta: float) -> np.ndarray:
    """Craig's link transform Rx(alpha) Tx(a) Rz(theta) Tz(d)."""
    ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
    return np.array([
        [ct, -st, 0.0, a],
        [st * ca, ct * ca, -sa, -sa * d],
        [st * sa, ct * sa, ca, ca * d],
        [0.0, 0.0, 0.0, 1.0],
    ])


def pup_joint_values(length_m: float, curvature_per_m: float, direction_rad: float) -> np.ndarray:
    """(q1..q5) of one section."""
    theta = curvature_per_m * length_m
    if abs(theta) < 1e-9:
        half = length_m / 2
    else:
        half = np.tan(theta / 2) / curvature_per_m
    return np.array([direction_rad, half, theta, half, -direction_rad])


def pup_section_transform(length_m: float, curvature_per_m: float, direction_rad: float):
    """4x4 base_T_tip of one section by the D-H chain."""
    out = np.eye(4)
    for (a, alpha, kind), q in zip(PUP_DH_TABLE, pup_joint_values(length_m, curvature_per_m,
                                                                   direction_rad), strict=True):
        d, theta = (q, 0.0) if kind == "prismatic" else (0.0, q)
        out = out @ modified_dh_transform(a, alpha, d, theta)
    return out


def pup_chain_transforms(arcs) -> np.ndarray:
    """arcs (N, 3) rows (s, kappa, phi) -> base_T_tip of every section (N, 4, 4)."""
    acc = np.eye(4)
    out = []
    for s, kappa, phi in np.atleast_2d(arcs):
        acc = acc @ pup_section_transform(s, kappa, phi)
        out.append(acc)
    return np.stack(out)
