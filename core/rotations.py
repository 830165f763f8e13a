"""Rotation helpers. The one place where quaternion conventions are converted.

viser and the config files use scalar-first quaternions (w, x, y, z); SciPy's Rotation is
scalar-last by default, so every conversion goes through here with scalar_first=True.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def skew(v) -> np.ndarray:
    """[v]x, the 3x3 cross-product matrix of a 3-vector."""
    x, y, z = (float(c) for c in v)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rotvec_to_matrix(rotvec) -> np.ndarray:
    """Rotation vector (..., 3) -> rotation matrix (..., 3, 3)."""
    return Rotation.from_rotvec(np.asarray(rotvec, float)).as_matrix()


def wxyz_to_matrix(wxyz) -> np.ndarray:
    """Scalar-first unit quaternion -> 3x3 rotation matrix (normalised first)."""
    return Rotation.from_quat(np.asarray(wxyz, float), scalar_first=True).as_matrix()


def matrix_to_wxyz(matrix) -> np.ndarray:
    """3x3 rotation matrix -> scalar-first unit quaternion."""
    return Rotation.from_matrix(np.asarray(matrix, float)).as_quat(scalar_first=True)


def make_transform(rotation, translation) -> np.ndarray:
    """4x4 homogeneous transform from a 3x3 rotation and a 3-vector translation."""
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = translation
    return out


def invert_transform(a_T_b) -> np.ndarray:
    """Inverse of a rigid 4x4 transform: a_T_b -> b_T_a."""
    out = np.eye(4)
    r = a_T_b[:3, :3]
    out[:3, :3] = r.T
    out[:3, 3] = -r.T @ a_T_b[:3, 3]
    return out
