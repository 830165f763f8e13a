"""The compiled kinematics (core.pcc_kernels) against a second model: core.pcc's numpy functions
chained by core.shape_jacobian's chain rule (feature_point_jacobian_bend, which is not compiled),
and the backbone's points against core.pcc.backbone_points. Finite differences of both are in
test_shape_jacobian.py."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from core.pcc import (
    backbone_points,
    bend_from_arc,
    chain_transforms,
    section_position_jacobian,
    section_transform,
)
from core.pcc_kernels import backbone_jacobians, tip_jacobian
from core.shape_jacobian import feature_point_jacobian_bend
from tests.conftest import arcs_strategy


def cut_robot(q: np.ndarray, k: int, f: float) -> np.ndarray:
    """The robot's first k sections and the (k+1)-th cut at fraction f: its last tip is the
    backbone point at fraction f of section k (0-based)."""
    out = q[: k + 1].copy()
    out[k] *= f
    return out


@given(st.integers(1, 4).flatmap(lambda n: arcs_strategy(n, max_theta=2.5)),
       st.lists(st.floats(0.01, 1.0), min_size=1, max_size=4))
def test_backbone_points_and_jacobians_match_the_numpy_model(arcs, fractions):
    q = bend_from_arc(*arcs.T)
    n, fr = len(q), np.array(fractions)
    points, jac = backbone_jacobians(np.ascontiguousarray(q), fr)
    assert points.shape == (n * len(fr), 3) and jac.shape == (n * len(fr), 3, 3 * n)
    for k in range(n):
        for i, f in enumerate(fr):
            row = k * len(fr) + i
            cut = cut_robot(q, k, f)
            np.testing.assert_allclose(points[row], chain_transforms(cut)[-1, :3, 3], atol=1e-12)
            # The cut robot's tip Jacobian in its own coordinates; section k's columns scale by
            # f (d p(f q) / dq = f Jp(f q)), the sections beyond k do not move it.
            expect = feature_point_jacobian_bend(cut)[-3:]
            expect[:, 3 * k:] *= f
            np.testing.assert_allclose(jac[row, :, : 3 * (k + 1)], expect, atol=1e-10)
            assert not np.any(jac[row, :, 3 * (k + 1):])


@given(st.integers(1, 4).flatmap(lambda n: arcs_strategy(n, max_theta=2.5)))
def test_tip_jacobian_matches_the_numpy_model(arcs):
    q = np.ascontiguousarray(bend_from_arc(*arcs.T))
    np.testing.assert_allclose(tip_jacobian(q), feature_point_jacobian_bend(q)[-3:], atol=1e-10)


def test_the_series_branch_joins_the_closed_form():
    """Either side of core.pcc's 0.1 rad switch the compiled sections agree with the numpy ones
    (which use the same switch) to the series' truncation."""
    for theta in (0.0, 1e-9, 0.0999999, 0.1, 0.1000001, 1.0):
        q = np.array([[0.12, theta * 0.6, theta * 0.8]])
        _, jac = backbone_jacobians(q, np.array([1.0]))
        np.testing.assert_allclose(jac[0], section_position_jacobian(q[0]), atol=1e-13)
        pts, _ = backbone_jacobians(q, np.array([0.5, 1.0]))
        np.testing.assert_allclose(pts, backbone_points(q, 2)[1:], atol=1e-14)


@given(st.integers(1, 4).flatmap(lambda n: arcs_strategy(n, max_theta=3.0)))
def test_chain_poses_are_the_product_of_the_section_transforms(arcs):
    q = bend_from_arc(*arcs.T)
    acc = np.eye(4)
    poses = chain_transforms(q)
    for k in range(len(q)):
        acc = acc @ section_transform(q[k])
        np.testing.assert_allclose(poses[k], acc, atol=1e-13)
