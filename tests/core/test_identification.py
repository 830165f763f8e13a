import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from core.identification import (
    Kinematics,
    fit,
    predict_tips,
    repeatability_floor_m,
)
from core.tendon_routing import TendonRouting
from core.tendons import lengths_from_arc
from tests.conftest import arcs_strategy

pytestmark = pytest.mark.sim_clock
RADIUS = 0.02


def arc_chain_tip(arcs: np.ndarray) -> np.ndarray:
    """The tip of chained constant-curvature arcs (s, kappa, phi), by the arc's geometry and
    scipy's rotations (a second model beside core.pcc's)."""
    pose_r, pose_t = Rotation.identity(), np.zeros(3)
    for s, kappa, phi in arcs:
        theta = kappa * s
        if abs(kappa) < 1e-12:
            local = np.array([0.0, 0.0, s])
        else:           # 1 - cos(theta) as 2 sin^2(theta / 2): exact for a nearly straight arc
            side = 2 * np.sin(theta / 2) ** 2 / kappa
            local = np.array([side * np.cos(phi), side * np.sin(phi), np.sin(theta) / kappa])
        turn = Rotation.from_euler("ZYZ", [phi, theta, -phi])     # intrinsic: Rz Ry Rz^-1
        pose_t = pose_t + pose_r.apply(local)
        pose_r = pose_r * turn
    return pose_t


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 3).flatmap(lambda n: arcs_strategy(n, max_theta=1.5)),
       st.lists(st.floats(-3, 3), min_size=3, max_size=3),
       st.lists(st.floats(-1, 1), min_size=3, max_size=3))
def test_the_predicted_tip_is_the_arcs_tip_through_the_base_pose(arcs, rotvec, position):
    n = len(arcs)
    lengths = lengths_from_arc(arcs[:, 0], arcs[:, 1], arcs[:, 2], RADIUS)   # the paper's map
    zero = np.full((n, 3), 0.25)
    kin = Kinematics(np.array(rotvec), np.array(position), np.zeros(n), np.ones(n),
                     np.zeros((n, 3)))
    tip = predict_tips(kin, TendonRouting.uniform(n, RADIUS), zero, (zero - lengths)[None])[0]
    want = Rotation.from_rotvec(rotvec).apply(arc_chain_tip(arcs)) + np.array(position)
    np.testing.assert_allclose(tip, want, atol=1e-9)


def test_on_exact_data_the_fit_finds_the_parameters():
    rng = np.random.default_rng(4)
    drawn = TendonRouting.uniform(2, RADIUS)
    zero = np.full((2, 3), 0.2)
    true = Kinematics(np.array([0.2, 0.1, -1.0]), np.array([0.05, -0.1, 0.6]),
                      np.deg2rad([0.0, 3.0]), np.array([1.06, 0.95]),
                      np.array([[0.5, -1.0, 0.0], [1.0, 0.0, -0.5]]) * 1e-3)
    d = rng.uniform(0.0, 0.04, (80, 2, 3))
    result = fit(drawn, zero, d, predict_tips(true, drawn, zero, d), noise_m=1e-4)
    k = result.kinematics
    assert result.residuals_m.max() < 1e-7
    np.testing.assert_allclose(k.angle_offsets_rad, true.angle_offsets_rad, atol=1e-6)
    np.testing.assert_allclose(k.radius_gains, true.radius_gains, rtol=1e-6)
    np.testing.assert_allclose(k.base_position_m, true.base_position_m, atol=1e-6)


def test_the_floor_is_the_scatter_of_repeated_commands():
    rng = np.random.default_rng(5)
    d = np.repeat(rng.uniform(0, 0.01, (50, 1, 3)), 4, axis=0)
    tips = np.repeat(rng.uniform(-1, 1, (50, 3)), 4, axis=0) + rng.normal(0, 0.001, (200, 3))
    assert repeatability_floor_m(d, tips) == pytest.approx(np.sqrt(3) * 0.001, rel=0.1)
    assert repeatability_floor_m(d[::4], tips[::4]) is None         # nothing repeated


def test_a_combination_the_jacobian_leaves_flat_is_named_apart_from_the_others():
    """Columns 1 and 2 move the residuals alike (their difference is flat), column 5 as 3 and
    4 together (3 + 4 - 5 is flat): two flat combinations, each named by its own parameters,
    though the SVD mixes them; a column that moves nothing is one alone."""
    from core.identification import undetermined_combinations

    rng = np.random.default_rng(0)
    r0, a, b, c, r6 = rng.normal(size=(5, 40))
    jac = np.column_stack([r0, a, a, b, c, b + c, r6, np.zeros(40)])
    names = [f"p{i}" for i in range(8)]
    found = undetermined_combinations(jac, names)
    assert sorted(found) == [("p1", "p2"), ("p3", "p4", "p5"), ("p7",)], found
    assert undetermined_combinations(rng.normal(size=(40, 5)), names[:5]) == ()
