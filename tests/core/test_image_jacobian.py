import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from core.camera_model import Intrinsics, features_from_points, points_from_features
from core.image_jacobian import image_jacobian, solve_blocks
from core.rotations import wxyz_to_matrix

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock

INTR = Intrinsics()
points = st.lists(st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(0.3, 1.5)),
                  min_size=1, max_size=4).map(np.array)
quats = st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda q: np.linalg.norm(q) > 0.1)


@given(points, quats)
def test_matches_derivative_of_projection(pts, q):
    cam_r_base = wxyz_to_matrix(q)
    feats = features_from_points(pts, INTR)
    jac = image_jacobian(feats, INTR, cam_r_base)
    h = 1e-7
    for i in range(pts.size):
        d = np.zeros(pts.size)
        d[i] = h
        dp = (cam_r_base @ d.reshape(-1, 3).T).T      # a base-frame displacement, seen in camera
        fd = (features_from_points(pts + dp, INTR) - features_from_points(pts - dp, INTR)) / (2 * h)
        np.testing.assert_allclose(jac[:, i], fd.ravel(), rtol=1e-5, atol=1e-3)


@given(points)
def test_block_solve_inverts(pts):
    feats = features_from_points(pts, INTR)
    jac = image_jacobian(feats, INTR, np.eye(3))
    v = np.arange(pts.size, dtype=float)
    from core.image_jacobian import image_jacobian_blocks
    np.testing.assert_allclose(solve_blocks(image_jacobian_blocks(feats, INTR, np.eye(3)), jac @ v),
                               v, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(points_from_features(feats, INTR), pts, atol=1e-12)
