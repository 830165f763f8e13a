"""The reference-shape solver, checked independently of it: the returned arcs go through the
paper's PUP model (not the solver's PCC code) and the paper's tendon equation; obstacle distances
are computed analytically, not by trimesh."""

import numpy as np
import pytest

from core import obstacles as ob
from core.amorph import Goal, SolverOptions, plane_normal_base, solve
from core.camera_model import Intrinsics, project, transform_points
from core.pcc import tip_positions
from core.pup import pup_chain_transforms, pup_section_transform
from core.reference_sampler import ReferenceSpace, sample_reference
from core.robot_model import RobotModel
from core.rotations import invert_transform, make_transform, wxyz_to_matrix
from core.tendons import lengths_from_arc

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock

INTR = Intrinsics()
CAM_T_BASE = make_transform(wxyz_to_matrix([0.7071068, -0.7071068, 0, 0]), [0, -0.25, 0.7])
CAM3_T_BASE = make_transform(wxyz_to_matrix([0.7071068, -0.7071068, 0, 0]), [0, -0.3, 0.95])
OFFSET = (0.0, 0.035, 0.0)


def robot(n):
    return RobotModel(n, 0.02, 0.08, 0.2, OFFSET, INTR, CAM_T_BASE if n == 2 else CAM3_T_BASE)


def arcs_array(sol):
    return np.array([[a["length_m"], a["curvature_per_m"], np.deg2rad(a["direction_deg"])]
                     for a in sol.arcs])


def check_solution(sol, r: RobotModel, goal_cam, opts=None):
    opts = opts or SolverOptions()
    arcs = arcs_array(sol)
    tip_cam = transform_points(r.cam_T_base, pup_chain_transforms(arcs)[-1, :3, 3])
    assert np.linalg.norm(tip_cam - goal_cam) < 0.5e-3
    assert np.linalg.norm(project(tip_cam, INTR) - project(goal_cam, INTR)) < 0.5
    lengths = lengths_from_arc(*arcs.T, r.tendon_radius_m)
    assert np.all(lengths >= r.length_min_m[:, None] - 1e-12)
    assert np.all(lengths <= r.length_max_m[:, None] + 1e-12)
    assert np.all(arcs[:, 0] * arcs[:, 1] <= opts.max_bend_rad + 1e-9)
    np.testing.assert_allclose(sol.tips_camera_m[-1], tip_cam, atol=1e-9)


def random_goals(n, count, seed):
    r = robot(n)
    space = ReferenceSpace(r)
    rng = np.random.default_rng(seed)
    goals = []
    for _ in range(count):
        _, bends = sample_reference(rng, space, s_shape=rng.random() < 0.3)
        goals.append(transform_points(r.cam_T_base, tip_positions(bends)[-1]))
    return goals


def test_sections_of_fixed_length_reach_goals_at_their_lengths():
    """The NiTi robot's three sections keep their lengths (the solver's unknowns are the bends):
    goals at the tips of random bends are reached exactly, every part inside its range; one
    beyond the straight robot is refused at a glance, saying how far it reaches."""
    from tests.core.test_amorph_reach_bound import niti

    r = niti()
    rng = np.random.default_rng(7)
    for _ in range(30):
        q = np.column_stack([r.fixed_lengths_m, rng.uniform(-0.6, 0.6, (3, 2))])
        goal = transform_points(r.cam_T_base, tip_positions(q)[-1])
        sol = solve(Goal(point_camera_m=tuple(goal)), r)
        assert sol.reachable, sol.reason
        np.testing.assert_allclose(sol.bend[:, 0], r.fixed_lengths_m)
        arcs = arcs_array(sol)
        tip_cam = transform_points(r.cam_T_base, pup_chain_transforms(arcs)[-1, :3, 3])
        assert np.linalg.norm(tip_cam - goal) < 0.5e-3
        rows, where = r.tendons.parts()
        parts = rows @ sol.bend.ravel()
        assert np.all(parts >= r.length_min_m[where]) and np.all(parts <= r.length_max_m[where])
        np.testing.assert_allclose(r.bend_from_lengths(sol.tendon_lengths_m), sol.bend,
                                   atol=1e-12)
    far = transform_points(r.cam_T_base, np.array([0.0, 0.0, 0.19]))
    sol = solve(Goal(point_camera_m=tuple(far)), r)
    assert not sol.reachable and "beyond its reach of 186 mm" in sol.reason


@pytest.mark.parametrize("n", [2, 3])
def test_random_reachable_goals_in_3d(n):
    r = robot(n)
    for goal in random_goals(n, 100, seed=n):
        sol = solve(Goal(point_camera_m=tuple(goal)), r)
        assert sol.reachable, sol.reason
        check_solution(sol, r, goal)


@pytest.mark.parametrize("n", [2, 3])
def test_goal_as_pixel_and_depth(n):
    r = robot(n)
    for goal in random_goals(n, 20, seed=10 + n):
        uv = project(goal, INTR)
        sol = solve(Goal(pixel=tuple(uv), depth_m=float(goal[2])), r)
        assert sol.reachable, sol.reason
        check_solution(sol, r, goal)


@pytest.mark.parametrize("n", [2, 3])
def test_plane_mode_bends_every_section_in_the_robot_plane(n):
    r = robot(n)
    normal = plane_normal_base(r)
    rng = np.random.default_rng(n)
    for _ in range(30):
        # A goal on a shape that lies in the plane, picked as a pixel.
        e = np.cross([0, 0, 1], normal)
        s = rng.uniform(0.09, 0.19, n)
        theta = rng.uniform(-1.2, 1.2, n)
        arcs = np.stack([s, np.abs(theta) / s, np.arctan2(e[1], e[0]) + np.pi * (theta < 0)], 1)
        if np.any(lengths_from_arc(*arcs.T, 0.02) < 0.081) or \
                np.any(lengths_from_arc(*arcs.T, 0.02) > 0.199):
            continue
        goal = transform_points(r.cam_T_base, pup_chain_transforms(arcs)[-1, :3, 3])
        uv = project(goal, INTR)
        if not INTR.contains(uv):
            continue
        sol = solve(Goal(pixel=tuple(uv), plane=True), r)
        assert sol.reachable, sol.reason
        got = arcs_array(sol)
        # Every point of every section lies in the plane (PUP chain, sampled).
        acc = np.eye(4)
        for length, kappa, phi in got:
            for f in np.linspace(0.1, 1.0, 10):
                p = (acc @ pup_section_transform(length * f, kappa, phi))[:3, 3]
                assert abs(p @ normal) < 1e-6
            acc = acc @ pup_section_transform(length, kappa, phi)
        tip_cam = transform_points(r.cam_T_base, acc[:3, 3])
        assert np.linalg.norm(project(tip_cam, INTR) - uv) < 0.5


def sphere_distance(points, centre, radius):
    return np.linalg.norm(points - centre, axis=1) - radius


def box_distance(points, centre, size):
    q = np.abs(points - centre) - np.asarray(size) / 2
    outside = np.linalg.norm(np.maximum(q, 0), axis=1)
    return outside + np.minimum(np.max(q, axis=1), 0)


def dense_backbone_base(sol):
    arcs = arcs_array(sol)
    pts, acc = [], np.eye(4)
    for length, kappa, phi in arcs:
        for f in np.linspace(0.0, 1.0, 200):
            pts.append((acc @ pup_section_transform(length * f, kappa, phi))[:3, 3])
        acc = acc @ pup_section_transform(length, kappa, phi)
    return np.array(pts)


@pytest.mark.parametrize("n", [2, 3])
def test_obstacles_in_the_way_keep_the_clearance(n):
    r = robot(n)
    base_T_cam = invert_transform(r.cam_T_base)
    solved = 0
    for i, goal in enumerate(random_goals(n, 12, seed=20 + n)):
        g_base = transform_points(base_T_cam, goal)
        # An obstacle beside the straight line from the base to the goal, half-way.
        mid = 0.5 * g_base
        side = np.cross(g_base, [0.0, 1.0, 0.0])
        side /= np.linalg.norm(side)
        clearance = 0.03
        if i % 2:
            centre, radius = mid + 0.04 * side, 0.02
            obstacle = ob.sphere(centre, radius)
            dist = lambda p, c=centre, rr=radius: sphere_distance(p, c, rr)  # noqa: E731
        else:
            centre, size = mid + 0.05 * side, np.array([0.03, 0.03, 0.03])
            obstacle = ob.box(centre, size)
            dist = lambda p, c=centre, sz=size: box_distance(p, c, sz)  # noqa: E731
        opts = SolverOptions(obstacles=(obstacle,), clearance_m=clearance)
        sol = solve(Goal(point_camera_m=tuple(goal)), r, opts)
        if not sol.reachable:
            assert "obstacle" in sol.reason
            continue
        solved += 1
        check_solution(sol, r, goal, opts)
        # Sphere facets lie inside the true sphere by < 0.3 % of its radius.
        assert dist(dense_backbone_base(sol)).min() >= clearance - 0.0002
        assert sol.clearance_mm >= clearance * 1e3 - 1e-3
    assert solved >= 8


def test_balance_does_what_it_says():
    r = robot(3)
    fewer_kappa = fewer_length = 0
    goals = random_goals(3, 10, seed=5)
    for goal in goals:
        # A tangent makes the single arc infeasible, so the modes must trade off differently.
        g = Goal(point_camera_m=tuple(goal), tangent_camera=(0.6, 0.8, 0.0), tangent_weight=2.0)
        by_kappa = solve(g, r, SolverOptions(balance="curvature"))
        by_length = solve(g, r, SolverOptions(balance="length"))
        assert by_kappa.reachable and by_length.reachable
        ka, kl = arcs_array(by_kappa), arcs_array(by_length)
        fewer_kappa += np.std(ka[:, 1]) < np.std(kl[:, 1]) - 1e-6
        fewer_length += np.std(kl[:, 0]) < np.std(ka[:, 0]) - 1e-6
    assert fewer_kappa == len(goals) and fewer_length == len(goals)


@pytest.mark.parametrize("n", [2, 3])
def test_hard_tangent_is_met(n):
    from core.pcc import chain_transforms
    r = robot(n)
    space = ReferenceSpace(r)
    rng = np.random.default_rng(30 + n)
    for _ in range(10):
        # Position and tangent of a shape that exists, so that the pair is reachable.
        _, bends = sample_reference(rng, space)
        pose = r.cam_T_base @ chain_transforms(bends)[-1]
        goal, t = pose[:3, 3], pose[:3, 2]
        sol = solve(Goal(point_camera_m=tuple(goal), tangent_camera=tuple(t)), r)
        assert sol.reachable, sol.reason
        check_solution(sol, r, goal)
        ee_axis = (r.cam_T_base @ pup_chain_transforms(arcs_array(sol))[-1])[:3, 2]
        assert np.degrees(np.arccos(np.clip(ee_axis @ t, -1, 1))) < 0.01


@pytest.mark.parametrize("goal, words", [
    (Goal(point_camera_m=(0.0, 0.5, 0.7)), "beyond its reach"),
    (Goal(point_camera_m=(0.0, -0.3, 0.7)), "above the robot's base"),
    (Goal(point_camera_m=(0.35, -0.24, 0.7)), "bending"),
])
def test_unreachable_goals_give_reasons_and_the_nearest_shape(goal, words):
    r = robot(2)
    sol = solve(goal, r)
    assert not sol.reachable and words in sol.reason
    assert sol.bend is not None
    lengths = lengths_from_arc(*arcs_array(sol).T, 0.02)
    assert np.all(lengths >= 0.08 - 1e-12) and np.all(lengths <= 0.2 + 1e-12)
    assert sol.residual_mm > 1.0


def test_goal_inside_an_obstacle_or_blocked():
    r = robot(2)
    goal = random_goals(2, 1, seed=3)[0]
    g_base = transform_points(invert_transform(r.cam_T_base), goal)
    sol = solve(Goal(point_camera_m=tuple(goal)), r,
                SolverOptions(obstacles=(ob.sphere(g_base, 0.02),)))
    assert not sol.reachable and "inside an obstacle" in sol.reason
    wall = ob.box([0.0, 0.0, 0.05], [0.5, 0.5, 0.01])   # a plate right under the base
    sol = solve(Goal(point_camera_m=tuple(goal)), r, SolverOptions(obstacles=(wall,)))
    assert not sol.reachable and "obstacle" in sol.reason


@pytest.mark.parametrize("goal, words", [
    (Goal(point_camera_m=(np.nan, 0.0, 0.7)), "finite"),
    (Goal(point_camera_m=(0.0, 0.0, -0.7)), "behind the camera"),
    (Goal(pixel=(np.nan, 10.0), depth_m=0.7), "finite"),
    (Goal(pixel=(-3.0, 10.0), depth_m=0.7), "outside"),
    (Goal(pixel=(640.0, 1000.0), plane=True), "outside"),
    (Goal(pixel=(640.0, 400.0), depth_m=-1.0), "positive"),
    (Goal(pixel=(640.0, 400.0), depth_m=np.nan), "positive"),
    (Goal(pixel=(640.0, 400.0)), "depth or plane"),
    (Goal(pixel=(640.0, 400.0), depth_m=0.7, plane=True), "depth or plane"),
    (Goal(), "exactly one goal"),
    (Goal(point_camera_m=(0.0, 0.0, 0.7), pixel=(1.0, 1.0)), "exactly one goal"),
    (Goal(point_camera_m=(0.0, 0.1, 0.7), tangent_camera=(0.0, 0.0, 0.0)), "tangent"),
])
def test_invalid_goals_are_refused_with_a_reason(goal, words):
    sol = solve(goal, robot(2))
    assert not sol.reachable and words in sol.reason
    assert sol.bend is None


def test_deterministic():
    r = robot(3)
    goal = tuple(random_goals(3, 1, seed=4)[0])
    a = solve(Goal(point_camera_m=goal), r)
    b = solve(Goal(point_camera_m=goal), r)
    np.testing.assert_array_equal(a.bend, b.bend)
    np.testing.assert_array_equal(a.features, b.features)


def test_warm_start_stays_close_to_the_current_shape():
    r = robot(3)
    space = ReferenceSpace(r)
    rng = np.random.default_rng(77)
    for _ in range(5):
        _, current = sample_reference(rng, space)
        _, other = sample_reference(rng, space)
        goal = transform_points(r.cam_T_base, tip_positions(other)[-1])
        cold = solve(Goal(point_camera_m=tuple(goal)), r)
        warm = solve(Goal(point_camera_m=tuple(goal)), r,
                     SolverOptions(warm_start_bend=current, warm_weight=1.0, balance="none"))
        assert cold.reachable and warm.reachable
        check_solution(warm, r, goal)
        scale = np.array([0.1, 1.0, 1.0])
        assert np.linalg.norm((warm.bend - current) / scale) <= \
            np.linalg.norm((cold.bend - current) / scale) + 1e-9


# A goal that a 30 mm box blocks for every shape: the search tries every start (a few hundred ms).
BLOCKED_GOAL = (0.14508, 0.05417, 0.80604)
BLOCKING_BOX_CENTRE = (0.02741, -0.05302, 0.17361)


def test_a_time_budget_gives_up_saying_so_and_returns_the_nearest_clear_shape():
    r = robot(2)
    goal = Goal(point_camera_m=BLOCKED_GOAL)
    box = ob.box(BLOCKING_BOX_CENTRE, [0.03, 0.03, 0.03])
    full = solve(goal, r, SolverOptions(obstacles=(box,), clearance_m=0.03))
    assert not full.reachable and not full.gave_up and "block" in full.reason
    quick = solve(goal, r, SolverOptions(obstacles=(box,), clearance_m=0.03,
                                         time_budget_ms=10.0))
    assert not quick.reachable and quick.gave_up
    assert quick.reason.startswith("gave up after") and "time budget" in quick.reason
    assert quick.solve_ms < full.solve_ms
    assert quick.to_json()["gave_up"] is True
    if quick.bend is not None:        # the best answer it had: within the limits and clear
        lengths = lengths_from_arc(*arcs_array(quick).T, 0.02)
        assert np.all(lengths >= 0.08 - 1e-7) and np.all(lengths <= 0.2 + 1e-7)
        assert quick.clearance_mm >= 30.0 - 1e-3


def test_a_budget_that_is_not_reached_changes_nothing():
    r = robot(3)
    for goal in random_goals(3, 5, seed=11):
        free = solve(Goal(point_camera_m=tuple(goal)), r)
        timed = solve(Goal(point_camera_m=tuple(goal)), r, SolverOptions(time_budget_ms=1e4))
        assert free.reachable and timed.reachable and not timed.gave_up
        np.testing.assert_allclose(timed.bend, free.bend, atol=1e-12)


def test_goals_beyond_reach_or_inside_an_obstacle_are_refused_without_a_search():
    r = robot(2)
    inside = ob.sphere(transform_points(r.base_T_cam, np.array(BLOCKED_GOAL)), 0.02)
    for goal, opts, words in (
            (Goal(point_camera_m=(0.0, 0.5, 0.7)), SolverOptions(time_budget_ms=1e-3),
             "beyond its reach"),
            (Goal(point_camera_m=BLOCKED_GOAL), SolverOptions(obstacles=(inside,),
                                                              time_budget_ms=1e-3), "inside")):
        sol = solve(goal, r, opts)
        assert not sol.reachable and not sol.gave_up and words in sol.reason
