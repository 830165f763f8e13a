"""What the tendons can hold (core.reach), against the tension balance solved as a linear
program (scipy.optimize.linprog): an independent computation of the same physics."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from core.amorph import Goal, solve
from core.camera_model import Intrinsics, transform_points
from core.reach import Reach, fit_reach
from core.reference_sampler import ReferenceSpace, sample_reference
from core.robot_model import RobotModel
from core.rotations import make_transform, wxyz_to_matrix
from core.tendons import TENDON_ANGLES_RAD, bend_from_lengths, lengths_from_arc

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock

EA, EI, D, L0 = 10.0, 0.005, 0.02, 0.2
K = D**2 * EA / (2 * EI)            # 0.4
REACH = Reach(L0, K)
U = np.stack([np.cos(TENDON_ANGLES_RAD), np.sin(TENDON_ANGLES_RAD)], axis=1)

arcs = st.tuples(st.floats(0.08, 0.2), st.floats(0.0, 2.0), st.floats(-np.pi, np.pi))


def tensions_exist(lengths) -> bool:
    """Tendon tensions T >= 0 that hold the section: sum T = EA (L0 - s) / L0 (the shortening)
    and d sum T_i u_i = (EI / L0) w (the bend, w the bend coordinates' (wx, wy))."""
    q = bend_from_lengths(lengths, D)
    force = EA * (L0 - q[0]) / L0
    moment = EI / L0 * q[1:]
    a_eq = np.vstack([np.ones(3), D * U.T])
    res = linprog(np.zeros(3), A_eq=a_eq, b_eq=np.concatenate([[force], moment]),
                  bounds=[(0, None)] * 3, method="highs")
    return res.status == 0


@settings(max_examples=200, deadline=None)
@given(arcs)
def test_holdable_exactly_when_tensions_exist(arc):
    s, theta, phi = arc
    lengths = lengths_from_arc(s, theta / s, phi, D)
    margin = np.min(REACH.margins_m(lengths))
    if abs(margin) > 1e-7:                         # away from the edge, where both agree
        assert (margin > 0) == tensions_exist(lengths)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(0.05, 0.25), min_size=6, max_size=6))
def test_the_linear_rows_are_the_margins(values):
    lengths = np.array(values).reshape(2, 3)
    g, h = REACH.linear_rows(2)
    np.testing.assert_allclose(g @ lengths.ravel() + h, REACH.margins_m(lengths).ravel(),
                               atol=1e-15)


@settings(max_examples=100, deadline=None)
@given(st.floats(0.09, 0.19), st.floats(-np.pi, np.pi))
def test_the_most_bend_is_on_the_edge(s, phi):
    most = REACH.max_bend_rad(s, phi, D)
    lengths = lengths_from_arc(s, most / s, phi, D)
    assert abs(np.min(REACH.margins_m(lengths))) < 1e-12
    # Towards a tendon twice as much as between two (the moment triangle's corner and edge).
    assert REACH.max_bend_rad(s, np.pi / 2, D) == pytest.approx(
        2 * REACH.max_bend_rad(s, np.pi / 2 + np.pi / 3, D))


def test_fit_recovers_the_coupling_from_edge_shapes():
    edge = [lengths_from_arc(s, REACH.max_bend_rad(s, phi, D) / s, phi, D)[None]
            for s in (0.11, 0.14, 0.17) for phi in (0.3, 1.9)]
    fitted, rows = fit_reach([(lengths, [int(np.argmin(REACH.margins_m(lengths)))])
                              for lengths in edge], D)
    assert fitted.bend_coupling == pytest.approx(K, rel=1e-9)
    assert fitted.rest_length_m == pytest.approx(L0, rel=1e-9)
    np.testing.assert_allclose(rows[:, 2], rows[:, 1], atol=1e-12)   # on the edge exactly


def test_problems_name_the_section_and_the_slack_tendon():
    lengths = np.vstack([lengths_from_arc(0.12, 3.0, 0.0, D),
                         lengths_from_arc(0.19, 4.0, np.pi / 2, D)])
    (problem,) = REACH.problems(lengths, D)
    assert problem.startswith("section 2 cannot hold its shape") and "slack" in problem


CAM = make_transform(wxyz_to_matrix([0.7071068, -0.7071068, 0, 0]), [0, -0.25, 0.7])
ROBOT = RobotModel(2, D, 0.08, 0.2, (0.0, 0.035, 0.0), Intrinsics(), CAM, reach=REACH)


def test_the_sampler_proposes_only_shapes_the_tendons_hold():
    rng = np.random.default_rng(4)
    space = ReferenceSpace(ROBOT)
    for _ in range(30):
        lengths, _ = sample_reference(rng, space)
        assert np.all(REACH.margins_m(lengths) >= space.reach_margin_m - 1e-12)
        assert all(tensions_exist(section) for section in lengths)


def test_the_solver_keeps_to_what_the_tendons_hold_and_says_why_when_it_cannot():
    free = dataclasses.replace(ROBOT, reach=None)
    near = transform_points(CAM, np.array([0.04, 0.02, 0.26]))       # short and bent: fine
    sol = solve(Goal(point_camera_m=tuple(near)), ROBOT)
    assert sol.reachable and np.all(REACH.margins_m(sol.tendon_lengths_m) >= 1e-3 - 1e-9)
    # Nearly straight out at full length but off the axis: PCC's box allows it, the tendons
    # do not (they cannot bend a section that is almost at its rest length).
    far = transform_points(CAM, np.array([0.09, 0.0, 0.37]))
    assert solve(Goal(point_camera_m=tuple(far)), free).reachable
    sol = solve(Goal(point_camera_m=tuple(far)), ROBOT)
    assert not sol.reachable
    assert "more than its tendons can hold" in sol.reason
