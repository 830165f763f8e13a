"""Benchmark: reference-shape solve times (median, p99) for 2 and 3 sections, without and with
obstacles in the way, and a plain baseline on the same goals: scipy.optimize.minimize over all
arc parameters (s, kappa, phi per section) from a fixed straight start, minimising the squared
distance to the goal within bounds on s and kappa, with its success rate and the time ratio.
Every time is also given in bare detections (bd, tests/benchmarks/machine_unit.py).

With an obstacle the solver runs with the app's interactive time budget
(core.amorph.INTERACTIVE_BUDGET_MS), as an operator's click does; the goals it gave up on are
counted. Targets (issue 12): median at least 10x faster than the baseline with 100 % reached;
p99 within 50 ms with an obstacle in the way.
Run: `make bench` (or `python tests/benchmarks/bench_amorph.py [--goals N]`).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
from scipy.optimize import minimize  # noqa: E402

from core import obstacles as ob  # noqa: E402
from core.amorph import INTERACTIVE_BUDGET_MS, Goal, SolverOptions, solve  # noqa: E402
from core.camera_model import Intrinsics, transform_points  # noqa: E402
from core.pcc import backbone_points, bend_from_arc, tip_positions  # noqa: E402
from core.reference_sampler import ReferenceSpace, sample_reference  # noqa: E402
from core.robot_model import RobotModel  # noqa: E402
from core.rotations import invert_transform, make_transform, wxyz_to_matrix  # noqa: E402
from core.tendons import lengths_from_arc  # noqa: E402
from tests.benchmarks.machine_unit import Units, bare_detection_ms  # noqa: E402

INTR = Intrinsics()
OFFSET = (0.0, 0.035, 0.0)


def setup(n: int):
    cam_T_base = make_transform(wxyz_to_matrix([0.7071068, -0.7071068, 0, 0]),
                                [0, -0.25, 0.7] if n == 2 else [0, -0.3, 0.95])
    robot = RobotModel(n, 0.02, 0.08, 0.2, OFFSET, INTR, cam_T_base)
    space = ReferenceSpace(robot)
    return robot, space


def goals_for(n: int, count: int, seed: int):
    robot, space = setup(n)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        _, bends = sample_reference(rng, space, s_shape=rng.random() < 0.3)
        out.append(transform_points(robot.cam_T_base, tip_positions(bends)[-1]))
    return robot, out


def workspace_goals(n: int, count: int, seed: int):
    """Goals drawn uniformly in the half ball of the robot's straight reach below its base
    (camera frame): reachable or not, as an operator's clicks may be."""
    robot, _ = setup(n)
    rng = np.random.default_rng(seed)
    reach = float(np.sum(robot.length_max_m))
    out = []
    while len(out) < count:
        p = rng.uniform(-reach, reach, 3)
        p[2] = abs(p[2])
        if np.linalg.norm(p) < reach:
            out.append(transform_points(robot.cam_T_base, p))
    return robot, out


def obstacle_in_the_way(robot: RobotModel, goal_cam, i: int):
    g = transform_points(invert_transform(robot.cam_T_base), goal_cam)
    side = np.cross(g, [0.0, 1.0, 0.0])
    side /= np.linalg.norm(side)
    if i % 2:
        return ob.sphere(0.5 * g + 0.04 * side, 0.02)
    return ob.box(0.5 * g + 0.05 * side, [0.03, 0.03, 0.03])


def baseline(robot: RobotModel, goal_cam):
    """scipy.optimize.minimize (L-BFGS-B, numerical gradients) over (s, kappa, phi) per section."""
    n = robot.sections
    goal = transform_points(invert_transform(robot.cam_T_base), goal_cam)
    mid = 0.5 * (robot.length_min_m + robot.length_max_m)
    x0 = np.tile([mid, 0.0, 0.0], n)                          # straight, fixed
    bounds = [(robot.length_min_m, robot.length_max_m), (0.0, 20.0), (-np.pi, np.pi)] * n

    def cost(x):
        a = x.reshape(n, 3)
        return float(np.sum((tip_positions(bend_from_arc(*a.T))[-1] - goal) ** 2)) * 1e4

    t0 = time.perf_counter()
    res = minimize(cost, x0, bounds=bounds)
    ms = (time.perf_counter() - t0) * 1e3
    a = res.x.reshape(n, 3)
    residual = np.linalg.norm(tip_positions(bend_from_arc(*a.T))[-1] - goal)
    lengths = lengths_from_arc(*a.T, robot.tendon_radius_m[:, None])
    ok = residual < 0.5e-3 and np.all(lengths >= robot.length_min_m[:, None] - 1e-9) and \
        np.all(lengths <= robot.length_max_m[:, None] + 1e-9)
    return ms, bool(ok)


def line(label, ms, unit: Units) -> str:
    ms = np.asarray(ms)
    return (f"  {label:<38} median {unit(np.median(ms))}   "
            f"p99 {unit(np.percentile(ms, 99))}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--goals", type=int, default=100)
    args = parser.parse_args()
    unit = Units(bare_detection_ms())
    print(unit.header())
    for n in (2, 3):
        robot, goals = goals_for(n, args.goals, seed=100 + n)
        solve(Goal(point_camera_m=tuple(goals[0])), robot)            # warm-up
        ours, ours_ok = [], 0
        for g in goals:
            sol = solve(Goal(point_camera_m=tuple(g)), robot)
            ours.append(sol.solve_ms)
            ours_ok += sol.reachable and sol.residual_mm < 0.5
        with_obs, obs_ok, gave_up, blocking, blocked_ms = [], 0, 0, 0, []
        for i, g in enumerate(goals):
            obstacle = obstacle_in_the_way(robot, g, i)
            opts = SolverOptions(obstacles=(obstacle,), clearance_m=0.03,
                                 time_budget_ms=INTERACTIVE_BUDGET_MS)
            sol = solve(Goal(point_camera_m=tuple(g)), robot, opts)
            with_obs.append(sol.solve_ms)
            obs_ok += sol.reachable
            gave_up += sol.gave_up
            # Was it really in the way: does the shape solved without it come too close?
            free = solve(Goal(point_camera_m=tuple(g)), robot)
            base_pts = backbone_points(free.bend, 80)
            if ob.min_clearance(base_pts, (obstacle,)) < 0.03:
                blocking += 1
                blocked_ms.append(sol.solve_ms)
        base, base_ok = zip(*(baseline(robot, g) for g in goals), strict=True)
        ratio = np.median(base) / np.median(ours)
        print(f"\n{n} sections, {len(goals)} random reachable goals (3-D mode)")
        print(line("ours, no obstacles", ours, unit) + f"   reached {ours_ok}/{len(goals)}")
        print(line("ours, an obstacle in the way", with_obs, unit)
              + f"   reached {obs_ok}/{len(goals)}, gave up (budget "
              f"{INTERACTIVE_BUDGET_MS:g} ms) on {gave_up}, the rest unreachable with a reason")
        print(line(f"  of which it blocked the free shape ({blocking})", blocked_ms, unit))
        print(line("baseline: minimize from straight", base, unit)
              + f"   reached {sum(base_ok)}/{len(goals)}")
        print(f"  time ratio baseline / ours (median): {ratio:.1f}x")
        fast = ratio >= 10 and ours_ok == len(goals)
        timely = np.percentile(with_obs, 99) <= 50
        print(f"  targets: median >= 10x faster than the baseline at 100 % reached: "
              f"{'met' if fast else 'NOT met'}; p99 <= 50 ms with an obstacle in the way: "
              f"{'met' if timely else 'NOT met'}")


if __name__ == "__main__":
    main()
