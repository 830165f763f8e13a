"""Tendon lengths <-> arc parameters of one origami section (Jones & Walker 2006, continuous limit).

Three tendons at radius d and angles psi = 90, 210, 330 degrees about the section axis:
    l_i = s (1 - kappa d cos(phi - psi_i))                          (the paper's l1, l2, l3)
In bend coordinates q = (s, wx, wy) (see core.pcc) this is linear:
    l = s - d M w,  M = [[cos psi_i, sin psi_i]]_i                  (3x2)
and since sum cos psi_i = sum sin psi_i = 0 and M^T M = 3/2 I, its inverse is linear too:
    s = mean(l),  w = -(2 / (3 d)) M^T l.
The paper's closed-form inverse (kappa from sqrt(g), phi from atan2) is kept as arc_from_lengths
and tested against the linear one.
"""

from __future__ import annotations

import numpy as np

TENDON_ANGLES_RAD = np.deg2rad([90.0, 210.0, 330.0])
_M = np.stack([np.cos(TENDON_ANGLES_RAD), np.sin(TENDON_ANGLES_RAD)], axis=1)  # (3, 2)


def lengths_from_arc(length_m, curvature_per_m, direction_rad, radius_m: float) -> np.ndarray:
    """The paper's equation:
    [s(1 - kd sin phi), s(1 + kd sin(pi/3 + phi)), s(1 - kd cos(pi/6 + phi))].

    Broadcasts over sections; returns (..., 3) in metres."""
    s = np.asarray(length_m, float)
    kd = np.asarray(curvature_per_m, float) * radius_m
    phi = np.asarray(direction_rad, float)
    return np.stack([
        s * (1 - kd * np.sin(phi)),
        s * (1 + kd * np.sin(np.pi / 3 + phi)),
        s * (1 - kd * np.cos(np.pi / 6 + phi)),
    ], axis=-1)


def arc_from_lengths(lengths_m, radius_m: float):
    """Closed-form inverse (Jones & Walker): lengths (..., 3) -> (s, kappa, phi).

    phi = 0 on a straight section."""
    l = np.asarray(lengths_m, float)
    l1, l2, l3 = l[..., 0], l[..., 1], l[..., 2]
    g = l1**2 + l2**2 + l3**2 - l1 * l2 - l2 * l3 - l1 * l3
    total = l1 + l2 + l3
    s = total / 3
    kappa = 2 * np.sqrt(np.maximum(g, 0.0)) / (radius_m * total)
    phi = np.where(g > 0, np.arctan2(np.sqrt(3) * (l2 + l3 - 2 * l1), 3 * (l2 - l3)), 0.0)
    return s, kappa, phi


def bend_from_lengths_matrix(radius_m: float) -> np.ndarray:
    """3x3 matrix B with q = B l for one section (q = (s, wx, wy), l = three tendon lengths)."""
    return np.vstack([np.full((1, 3), 1 / 3), -(2 / (3 * radius_m)) * _M.T])


def lengths_from_bend_matrix(radius_m: float) -> np.ndarray:
    """3x3 matrix C with l = C q; C = B^-1."""
    return np.hstack([np.ones((3, 1)), -radius_m * _M])


def bend_from_lengths(lengths_m, radius_m: float) -> np.ndarray:
    """Tendon lengths (..., 3) -> bend coordinates (..., 3)."""
    return np.asarray(lengths_m, float) @ bend_from_lengths_matrix(radius_m).T


def lengths_from_bend(q, radius_m: float) -> np.ndarray:
    """Bend coordinates (..., 3) -> tendon lengths (..., 3)."""
    return np.asarray(q, float) @ lengths_from_bend_matrix(radius_m).T
