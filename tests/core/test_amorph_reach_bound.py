"""core.amorph.reach_bound against an independent computation: shapes drawn within the limits
(lengths, bending, every tendon part inside its section's range, checked through the tendon
map's own rows), their tips from the paper's PUP chain (core.pup, not the PCC code the solver
uses), must all lie within the bound in their direction. And the solver refuses a goal beyond
it at a glance, with the reason in words."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.amorph import Goal, SolverOptions, solve
from core.amorph.reach_bound import reach_bound_for, section_chord_bounds
from core.camera_model import Intrinsics, transform_points
from core.pup import pup_chain_transforms
from core.robot_model import RobotModel
from core.rotations import make_transform, wxyz_to_matrix

pytestmark = pytest.mark.sim_clock

CAM_T_BASE = make_transform(wxyz_to_matrix([0.7071068, -0.7071068, 0, 0]), [0, -0.3, 0.9])
MARGIN_M = SolverOptions().length_margin_m


def paper(n):
    return RobotModel(n, 0.02, 0.08, 0.2, (0.0, 0.035, 0.0), Intrinsics(), CAM_T_BASE)


def tapered():
    """Four tendons a section, each routed from the base, radii and angles per section."""
    return RobotModel(3, (0.014, 0.011, 0.008), (0.07, 0.06, 0.05), (0.16, 0.14, 0.12),
                      (0.0, 0.03, 0.0), Intrinsics(), CAM_T_BASE,
                      tendon_angles_deg=tuple(tuple(45.0 + 90.0 * t + 15.0 * k for t in range(4))
                                              for k in range(3)),
                      routing="from_base")


def niti():
    """Three sections of fixed length (the NiTi robot's), three tendons each from the base:
    the parts range over the length -+ 4.5 mm x 90 deg."""
    lengths = (0.06, 0.0625, 0.064)
    reach = 0.0045 * np.pi / 2
    return RobotModel(3, 0.0045, tuple(v - reach for v in lengths),
                      tuple(v + reach for v in lengths), (0.0, 0.0125, 0.0), Intrinsics(),
                      CAM_T_BASE, tendon_angles_deg=tuple(tuple(90.0 + 120.0 * t + 30.0 * k
                                                                for t in range(3))
                                                          for k in range(3)),
                      routing="from_base", fixed_lengths_m=lengths, pretension_m=0.001)


ROBOTS = {"paper 2": paper(2), "paper 3": paper(3), "tapered from the base": tapered(),
          "fixed lengths": niti()}


@st.composite
def shapes_near_the_limits(draw, robot: RobotModel, max_bend_rad: float):
    """(N, 3) arcs (s, kappa, phi), most of them long and bent hard (where the bound is tight)."""
    n = robot.sections
    rows = []
    for k in range(n):
        lo, hi = robot.length_min_m[k], robot.length_max_m[k] - MARGIN_M
        s = (draw(st.one_of(st.floats(lo, hi), st.floats(hi - 0.02, hi)))
             if robot.fixed_lengths_m is None else robot.fixed_lengths_m[k])
        theta = draw(st.one_of(st.floats(0.0, max_bend_rad),
                               st.floats(0.8 * max_bend_rad, max_bend_rad)))
        phi = draw(st.floats(-np.pi, np.pi))
        rows.append((s, theta / s, phi))
    return np.array(rows)


def within_limits(robot: RobotModel, arcs, max_bend_rad: float) -> bool:
    s, kappa, phi = arcs.T
    theta = kappa * s
    q = np.column_stack([s, theta * np.cos(phi), theta * np.sin(phi)])
    parts, where = robot.tendons.parts()
    l = parts @ q.ravel()
    return bool(np.all(theta <= max_bend_rad) and
                np.all(l >= robot.length_min_m[where] + MARGIN_M) and
                np.all(l <= robot.length_max_m[where] - MARGIN_M))


@pytest.mark.parametrize("name", sorted(ROBOTS))
@pytest.mark.parametrize("max_bend_deg", [90.0, 60.0])
@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_every_tip_within_the_limits_lies_within_the_bound(name, max_bend_deg, data):
    robot, max_bend = ROBOTS[name], np.deg2rad(max_bend_deg)
    arcs = data.draw(shapes_near_the_limits(robot, max_bend))
    if not within_limits(robot, arcs, max_bend):
        return                                  # outside the limits: the bound says nothing
    tip = pup_chain_transforms(arcs)[-1, :3, 3]
    dist = np.linalg.norm(tip)
    polar = np.arccos(np.clip(tip[2] / dist, -1.0, 1.0))
    bound = reach_bound_for(robot, max_bend, MARGIN_M)
    assert dist <= bound.bound_m(polar) + 1e-12


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_the_bound_is_tight_along_the_axis_and_falls_with_the_angle(name):
    robot = ROBOTS[name]
    bound = reach_bound_for(robot, np.deg2rad(90.0), MARGIN_M)
    along = bound.bound_m(0.0)
    straight = float(np.sum(robot.length_max_m - MARGIN_M)   # every section straight, longest
                     if robot.fixed_lengths_m is None else np.sum(robot.fixed_lengths_m))
    assert straight <= along <= straight + 1e-3
    values = [bound.bound_m(b) for b in np.linspace(0.0, np.pi, 37)]
    assert np.all(np.diff(values) <= 1e-12)
    # Sideways the robot must bend, and bending costs reach: well inside the sphere.
    assert bound.bound_m(np.pi / 2) < 0.9 * straight


def test_a_map_with_a_part_spanning_two_sections_is_not_bounded():
    row = np.array([[1.0, 0.02, 0.0, 0.0, 0.01, 0.0]])           # section 1's shape in it
    assert section_chord_bounds(row, np.array([0]), np.array([0.2, 0.2]), np.deg2rad(90.0),
                                MARGIN_M) is None


def test_a_goal_beyond_the_bound_is_refused_at_a_glance_with_the_reason():
    robot = paper(2)
    goal_base = 0.35 * np.array([np.sin(np.deg2rad(88.0)), 0.0, np.cos(np.deg2rad(88.0))])
    sol = solve(Goal(point_camera_m=tuple(transform_points(robot.cam_T_base, goal_base))), robot)
    assert not sol.reachable and not sol.gave_up
    assert "at 88 deg from its axis" in sol.reason and "that any shape" in sol.reason
    assert "bending at most 90 deg per section" in sol.reason
    # Its nearest shape is still given (the preview shows how close the robot gets).
    assert sol.arcs and sol.residual_mm > 10.0
