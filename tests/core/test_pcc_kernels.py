"""The compiled kinematics (core.pcc_kernels) against a second model: core.pcc's numpy functions
chained by the chain rule written here in numpy (numpy_feature_jacobian, what
core.shape_jacobian.feature_point_jacobian_bend was before it was compiled), and the backbone's
points against core.pcc.backbone_points. Finite differences of the Jacobians are in
test_shape_jacobian.py."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from core.pcc import (
    backbone_points,
    bend_from_arc,
    chain_transforms,
    section_angular_jacobian,
    section_position_jacobian,
    section_transform,
)
from core.pcc_kernels import backbone_jacobians, feature_jacobian, tip_jacobian
from core.rotations import skew
from core.shape_jacobian import feature_point_jacobian_bend
from core.state_estimation import bend_from_feature_point, bend_from_tip_point
from tests.conftest import arcs_strategy


def numpy_feature_jacobian(qs, marker_offset_m=(0.0, 0.0, 0.0)) -> np.ndarray:
    """d P / dq (3N, 3N) of the feature points p_k + R_k m_k, by core.pcc's numpy functions:
    block (k, j) = R_j (Jp_j - [R_j^T (P_k - p_j)]x A_j) for j <= k."""
    qs = np.atleast_2d(np.asarray(qs, float))
    n = len(qs)
    poses = chain_transforms(qs)
    m = np.broadcast_to(np.asarray(marker_offset_m, float), (n, 3))
    points = poses[:, :3, 3] + np.einsum("nij,nj->ni", poses[:, :3, :3], m)
    jac = np.zeros((3 * n, 3 * n))
    base_rot = np.eye(3)
    for j in range(n):
        jp, ang, tip_j = section_position_jacobian(qs[j]), section_angular_jacobian(qs[j]), \
            poses[j, :3, 3]
        for k in range(j, n):
            lever = base_rot.T @ (points[k] - tip_j)
            jac[3 * k:3 * k + 3, 3 * j:3 * j + 3] = base_rot @ (jp - skew(lever) @ ang)
        base_rot = poses[j, :3, :3]
    return jac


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
            expect = numpy_feature_jacobian(cut)[-3:]
            expect[:, 3 * k:] *= f
            np.testing.assert_allclose(jac[row, :, : 3 * (k + 1)], expect, atol=1e-10)
            assert not np.any(jac[row, :, 3 * (k + 1):])


@given(st.integers(1, 4).flatmap(lambda n: arcs_strategy(n, max_theta=2.5)))
def test_tip_jacobian_matches_the_numpy_model(arcs):
    q = np.ascontiguousarray(bend_from_arc(*arcs.T))
    np.testing.assert_allclose(tip_jacobian(q), numpy_feature_jacobian(q)[-3:], atol=1e-10)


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


offsets = st.lists(st.floats(-0.02, 0.02), min_size=3, max_size=3)


@given(st.integers(1, 4).flatmap(lambda n: st.tuples(arcs_strategy(n, max_theta=2.5),
                                                     st.lists(offsets, min_size=n, max_size=n))))
def test_feature_jacobian_matches_the_numpy_model(arcs_and_offsets):
    arcs, m = arcs_and_offsets
    q = np.ascontiguousarray(bend_from_arc(*arcs.T))
    m = np.array(m)
    np.testing.assert_allclose(feature_jacobian(q, m), numpy_feature_jacobian(q, m), atol=1e-10)
    # The wrapper takes one offset for every section too.
    np.testing.assert_allclose(feature_point_jacobian_bend(q, m[0]),
                               numpy_feature_jacobian(q, m[0]), atol=1e-10)


def numpy_arc_to_feature_point(target, m, iterations=8, tol_m=1e-10):
    """Newton's method for the arc whose marker point p(q) + R(q) m is at target, by core.pcc's
    numpy functions (what core.state_estimation.bend_from_feature_point was before it was
    compiled)."""
    q = bend_from_tip_point(target - m)
    residual = np.inf
    for _ in range(iterations):
        pose = section_transform(q)
        rm = pose[:3, :3] @ m
        diff = pose[:3, 3] + rm - target
        residual = float(np.linalg.norm(diff))
        if residual < tol_m:
            break
        jac = section_position_jacobian(q) - skew(rm) @ section_angular_jacobian(q)
        q = q - np.linalg.lstsq(jac, diff, rcond=None)[0]
        q[0] = max(q[0], 1e-6)
    return q, residual


@given(arcs_strategy(1, max_theta=2.5, allow_straight=False), offsets)
def test_the_arc_to_a_feature_point_matches_the_numpy_model(arc, m):
    """Where numpy's Newton converges, the compiled one finds the same arc. (Near a marker
    offset a third of a short, strongly bent section's length, neither converges in 8 steps:
    the estimate's fit residual says so.)"""
    q = bend_from_arc(*arc.T)[0]
    m = np.array(m)
    pose = section_transform(q)
    target = pose[:3, 3] + pose[:3, :3] @ m
    expect, expect_residual = numpy_arc_to_feature_point(target, m)
    found, residual = bend_from_feature_point(target, m)
    if expect_residual < 1e-9:
        np.testing.assert_allclose(found, expect, atol=1e-9)
        assert residual < 1e-9


@given(st.floats(0.08, 0.25), st.floats(0.0, 2.0), st.floats(-np.pi, np.pi),
       st.floats(0.0, 0.015))
def test_the_arc_to_a_feature_point_puts_its_marker_there(length_m, theta, phi, cap_m):
    """A marker on a cap along the tip's axis (the robot's), any bend up to 2 rad: Newton lands
    it on the target, computed by core.pcc's numpy section_transform."""
    q = bend_from_arc(length_m, theta / length_m, phi)
    m = np.array([0.0, 0.0, cap_m])
    pose = section_transform(q)
    target = pose[:3, 3] + pose[:3, :3] @ m
    found, residual = bend_from_feature_point(target, m)
    got = section_transform(found)
    np.testing.assert_allclose(got[:3, 3] + got[:3, :3] @ m, target, atol=1e-9)
    assert residual < 1e-9
