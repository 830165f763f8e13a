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


@given(st.integers(1, 3).flatmap(lambda n: arcs_strategy(n, max_theta=1.2)), OFFSETS,
       st.floats(0.0, 0.002))
def test_sections_of_fixed_length_are_fitted_at_it(arcs, offset, noise_m):
    """Exact features of arcs at the sections' fixed lengths give the arcs back; a marker moved
    off them (along the tip's axis: no arc of that length reaches it) gives an arc of that
    length whose marker is as near as it can be (no nearby bend is nearer)."""
    from core.state_estimation import bend_at_length

    q = bend_from_arc(*arcs.T)
    fixed = tuple(q[:, 0])
    tendons = TendonRouting.uniform(len(q), RADIUS, fixed_lengths_m=fixed)
    pts = transform_points(CAM_T_BASE, feature_points(q, offset))
    assume(np.all(pts[:, 2] > 0.05))
    est = estimate_shape(features_from_points(pts, INTR), np.ones(len(q), bool),
                         np.zeros_like(q), intrinsics=INTR,
                         base_T_cam=invert_transform(CAM_T_BASE), tendons=tendons,
                         marker_offset_m=offset)
    np.testing.assert_allclose(est.bend, q, atol=1e-8)
    np.testing.assert_allclose(est.fit_residual_m, 0.0, atol=1e-9)
    # One section, its marker pushed along the tip's axis by noise_m.
    pose = make_transform(np.eye(3), [0, 0, 0])
    from core.pcc import section_transform

    pose = section_transform(q[0])
    target = pose[:3, 3] + pose[:3, :3] @ (np.array(offset) + [0.0, 0.0, noise_m])
    fitted, left = bend_at_length(target, offset, fixed[0], q[0])
    assert fitted[0] == fixed[0]

    def distance(bend):
        p = section_transform(np.array([fixed[0], *bend]))
        return np.linalg.norm(p[:3, 3] + p[:3, :3] @ np.array(offset) - target)

    assert left == pytest.approx(distance(fitted[1:]), abs=1e-12)
    for step in ([1e-4, 0], [-1e-4, 0], [0, 1e-4], [0, -1e-4]):
        assert distance(fitted[1:] + step) >= left - 1e-12
