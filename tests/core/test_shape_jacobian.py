"""The analytical shape Jacobian against central finite differences of the forward kinematics."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from core.pcc import feature_points
from core.shape_jacobian import shape_jacobian
from core.tendons import bend_from_lengths, lengths_from_arc
from tests.conftest import RADIUS, arcs_strategy

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock

OFFSETS = st.sampled_from([(0.0, 0.0, 0.0), (0.0, 0.027, 0.0), (0.01, -0.02, 0.005)])


def finite_difference(lengths, offset, h=1e-7):
    flat = lengths.ravel()

    def points(v):
        return feature_points(bend_from_lengths(v.reshape(-1, 3), RADIUS), offset).ravel()

    cols = []
    for i in range(flat.size):
        d = np.zeros_like(flat)
        d[i] = h
        cols.append((points(flat + d) - points(flat - d)) / (2 * h))
    return np.stack(cols, axis=1)


@given(st.integers(1, 4).flatmap(lambda n: arcs_strategy(n, max_theta=2.5)), OFFSETS)
def test_matches_finite_differences(arcs, offset):
    lengths = lengths_from_arc(*arcs.T, RADIUS)
    jac = shape_jacobian(lengths, RADIUS, offset)
    np.testing.assert_allclose(jac, finite_difference(lengths, offset), atol=2e-6)


def test_straight_and_fully_retracted():
    for lengths in (np.full((3, 3), 0.08), np.full((2, 3), 0.2)):
        for offset in ((0, 0, 0), (0, 0.027, 0)):
            np.testing.assert_allclose(shape_jacobian(lengths, RADIUS, offset),
                                       finite_difference(lengths, offset), atol=2e-6)


@given(st.integers(2, 4).flatmap(lambda n: arcs_strategy(n)))
def test_block_lower_triangular(arcs):
    n = len(arcs)
    jac = shape_jacobian(lengths_from_arc(*arcs.T, RADIUS), RADIUS)
    for k in range(n):
        assert np.all(jac[3 * k:3 * k + 3, 3 * (k + 1):] == 0.0)


@given(st.integers(1, 3).flatmap(lambda n: arcs_strategy(n, max_theta=2.0)))
def test_end_effector_angular_jacobian_matches_finite_differences(arcs):
    from core.pcc import bend_from_arc, chain_transforms
    from core.shape_jacobian import end_effector_angular_jacobian_bend
    q = bend_from_arc(*arcs.T)
    jac = end_effector_angular_jacobian_bend(q)
    r0 = chain_transforms(q)[-1, :3, :3]
    h = 1e-7
    for i in range(q.size):
        d = np.zeros(q.size)
        d[i] = h
        rp = chain_transforms((q.ravel() + d).reshape(-1, 3))[-1, :3, :3]
        rm = chain_transforms((q.ravel() - d).reshape(-1, 3))[-1, :3, :3]
        dr = (rp - rm) / (2 * h) @ r0.T        # = [omega]x
        np.testing.assert_allclose([dr[2, 1], dr[0, 2], dr[1, 0]], jac[:, i], atol=1e-6)


@given(st.integers(1, 3).flatmap(lambda n: arcs_strategy(n, max_theta=2.0)))
def test_backbone_point_jacobians_match_finite_differences(arcs):
    from core.pcc import bend_from_arc
    from core.shape_jacobian import backbone_point_jacobians_bend
    q = bend_from_arc(*arcs.T)
    fr = [0.25, 0.5, 1.0]
    pts, jac = backbone_point_jacobians_bend(q, fr)
    h = 1e-7
    for i in range(q.size):
        d = np.zeros(q.size)
        d[i] = h
        pp = backbone_point_jacobians_bend((q.ravel() + d).reshape(-1, 3), fr)[0]
        pm = backbone_point_jacobians_bend((q.ravel() - d).reshape(-1, 3), fr)[0]
        np.testing.assert_allclose(jac[:, :, i], (pp - pm) / (2 * h), atol=2e-6)
    from core.pcc import backbone_points
    np.testing.assert_allclose(pts[2::3], backbone_points(q, 1)[1:], atol=1e-12)


@given(st.integers(1, 4).flatmap(lambda n: arcs_strategy(n, max_theta=2.5)))
def test_tip_jacobian_matches_finite_differences_of_the_tip(arcs):
    from core.pcc import bend_from_arc, tip_positions
    from core.shape_jacobian import tip_position_jacobian_bend

    q = bend_from_arc(*arcs.T)
    h = 1e-7
    cols = []
    for i in range(q.size):
        d = np.zeros(q.size)
        d[i] = h
        cols.append((tip_positions((q.ravel() + d).reshape(q.shape))[-1]
                     - tip_positions((q.ravel() - d).reshape(q.shape))[-1]) / (2 * h))
    np.testing.assert_allclose(tip_position_jacobian_bend(q), np.stack(cols, axis=1), atol=2e-6)
