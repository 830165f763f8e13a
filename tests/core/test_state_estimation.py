import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from core.camera_model import Intrinsics, features_from_points, transform_points
from core.pcc import bend_from_arc, feature_points
from core.rotations import invert_transform, make_transform, wxyz_to_matrix
from core.state_estimation import bend_from_tip_point, estimate_shape
from core.tendon_routing import TendonRouting
from core.tendons import lengths_from_bend
from tests.conftest import RADIUS, arcs_strategy

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock

INTR = Intrinsics()
CAM_T_BASE = make_transform(wxyz_to_matrix([0.7071068, -0.7071068, 0, 0]), [0, -0.25, 0.7])
OFFSETS = st.sampled_from([(0.0, 0.0, 0.0), (0.0, 0.027, 0.0)])


@given(arcs_strategy(1, max_theta=3.0))
def test_tip_point_inverse(arcs):
    q = bend_from_arc(*arcs.T)[0]
    tip = feature_points(q[None], (0, 0, 0))[0]
    np.testing.assert_allclose(bend_from_tip_point(tip), q, atol=1e-9)


@given(st.integers(1, 4).flatmap(lambda n: arcs_strategy(n, max_theta=1.5)), OFFSETS)
def test_estimate_recovers_the_shape_from_exact_features(arcs, offset):
    q = bend_from_arc(*arcs.T)
    pts = transform_points(CAM_T_BASE, feature_points(q, offset))
    # A tip behind the camera (four long sections can reach past it) has no image: no feature
    # to recover it from (test_missing_marker_keeps_previous_and_flags is that case).
    assume(np.all(pts[:, 2] > 0.05))
    feats = features_from_points(pts, INTR)
    est = estimate_shape(feats, np.ones(len(q), bool), np.zeros_like(q), intrinsics=INTR,
                         base_T_cam=invert_transform(CAM_T_BASE),
                         tendons=TendonRouting.uniform(len(q), RADIUS),
                         marker_offset_m=offset)
    np.testing.assert_allclose(est.bend, q, atol=1e-8)
    np.testing.assert_allclose(est.lengths_m, lengths_from_bend(q, RADIUS), atol=1e-9)
    assert not est.stale.any()


def test_missing_marker_keeps_previous_and_flags():
    q = bend_from_arc(np.array([0.1, 0.12]), np.array([3.0, 4.0]), np.array([0.2, 1.0]))
    offset = (0.0, 0.027, 0.0)
    feats = features_from_points(transform_points(CAM_T_BASE, feature_points(q, offset)), INTR)
    feats[0] = np.nan
    previous = q + np.array([[0.001, 0.01, 0.0], [0.0, 0.0, 0.0]])
    est = estimate_shape(feats, np.array([False, True]), previous, intrinsics=INTR,
                         base_T_cam=invert_transform(CAM_T_BASE),
                         tendons=TendonRouting.uniform(len(q), RADIUS),
                         marker_offset_m=offset)
    np.testing.assert_array_equal(est.bend[0], previous[0])
    assert est.stale.tolist() == [True, False]
    assert np.all(np.isfinite(est.bend))
