"""Block-diagonal image Jacobian of the 2-1/2-D features f_i = [u_i, v_i, log Z_i] of N points
seen by a fixed camera (DESIGN.md, checked). For a point P = (X, Y, Z) in the camera frame,

    d/dt [u, v, log Z] = L(u, v, Z) dP/dt,  L = (1/Z) [[fx, 0, -(u - cx)],
                                                      [0, fy, -(v - cy)],
                                                      [0,  0,  1      ]]

The paper's 3x3 block writes lambda for the focal length and leaves (3,3) as -1; the form above is
the one that matches d/dt of the projection (tested by finite differences). Point velocities
come from the robot in its base frame, so J_img' = blockdiag(L_i R_cam_base).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import block_diag

from core.camera_model import Intrinsics


def interaction_blocks(features, intr: Intrinsics) -> np.ndarray:
    """L_i for every feature row [u, v, log Z]: (N, 3) -> (N, 3, 3), in px/m and 1/m."""
    f = np.atleast_2d(np.asarray(features, float))
    inv_z = np.exp(-f[:, 2])
    out = np.zeros((len(f), 3, 3))
    out[:, 0, 0] = intr.fx * inv_z
    out[:, 0, 2] = -(f[:, 0] - intr.cx) * inv_z
    out[:, 1, 1] = intr.fy * inv_z
    out[:, 1, 2] = -(f[:, 1] - intr.cy) * inv_z
    out[:, 2, 2] = inv_z
    return out


def image_jacobian_blocks(features, intr: Intrinsics, cam_R_base) -> np.ndarray:
    """Blocks of J_img' (N, 3, 3): base-frame point velocities -> feature velocities."""
    return interaction_blocks(features, intr) @ np.asarray(cam_R_base, float)


def image_jacobian(features, intr: Intrinsics, cam_R_base) -> np.ndarray:
    """J_img' as a dense block-diagonal (3N, 3N) matrix (for inspection and tests)."""
    return block_diag(*image_jacobian_blocks(features, intr, cam_R_base))


def solve_blocks(blocks, error) -> np.ndarray:
    """J_img'^+ e computed block by block (each block is invertible while Z > 0).

    blocks (N, 3, 3), error (N, 3) or (3N,) -> base-frame point velocities (3N,)."""
    e = np.asarray(error, float).reshape(len(blocks), 3, 1)
    return np.linalg.solve(blocks, e).reshape(-1)
