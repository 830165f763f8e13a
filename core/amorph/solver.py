"""Solving a goal: the starts, SLSQP runs under the time budget, obstacles, the nearest shape
and the reason in words when the goal cannot be reached."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from scipy.optimize import minimize

from core.amorph.goal import (
    BALANCE_MODES,
    Goal,
    InvalidGoal,
    Solution,
    SolverOptions,
    plane_normal_base,
    resolve_goal,
)
from core.amorph.problem import (
    _FTOL,
    _FTOL_SEARCH,
    _INACTIVE_MARGIN,
    _SEARCH_SHARE,
    _Budget,
    _Problem,
)
from core.amorph.reach_bound import reach_bound_for
from core.camera_model import features_from_points, project, transform_points
from core.obstacles import min_clearance
from core.pcc import backbone_points, chain_transforms
from core.robot_model import RobotModel
from core.state_estimation import bend_from_tip_point

# The polish's steps at most (_polish): enough for the shapes that settle, and a bound on the few
# that crawl.
_POLISH_MAXITER = 30
# A goal this far beyond the reach bound is refused by it (the solver's goal tolerance is 1e-5 m:
# a goal on the bound's edge is left to the search).
_BOUND_TOLERANCE_M = 1e-4


def _starts(problem: _Problem, goal_base: np.ndarray) -> list[np.ndarray]:
    robot, n = problem.robot, problem.n
    starts = []
    arc = bend_from_tip_point(goal_base) if goal_base[2] > 0 else None
    if arc is not None and np.all(np.isfinite(arc)) and arc[0] > 0:
        starts.append(problem.x_of(np.tile(arc / n, (n, 1))))
    if problem.opts.warm_start_bend is not None:
        starts.append(problem.x_of(problem.opts.warm_start_bend))
    mid = 0.5 * (robot.length_min_m + robot.length_max_m)         # (N,)
    direction = goal_base[:2] / max(np.linalg.norm(goal_base[:2]), 1e-9)
    starts.append(problem.x_of(np.column_stack([mid, np.tile(0.3 * direction, (n, 1))])))
    return starts


def _first_feasible(problem: _Problem, starts, hard_tangent: bool):
    for x0 in starts:
        if problem.budget.spent():
            return None
        settled = _settled(problem, x0, hard_tangent)
        if settled is not None:
            return settled
        x, ok = _run(problem, x0, hard_tangent)
        if ok:
            return x
    return None


def _settled(problem: _Problem, x0, hard_tangent: bool):
    """SLSQP's first iteration, in closed form, when only the goal equality is in play: from a
    start on the goal with every inequality far from active, the step is the objective's gradient
    projected on the goal's tangent space (SLSQP starts with an identity Hessian), shortened until
    the objective does not rise. If that changes the objective by less than the stopping
    tolerance, SLSQP would stop there too: the shape is
    returned without the call (about 0.6 ms of scipy's set-up, most of a typical solve), else
    None. The geometric start (the arc cut in equal pieces) is usually such a shape."""
    if hard_tangent or problem.opts.obstacles or not problem.with_goal:
        return None
    if np.min(problem.limits(x0)) < _INACTIVE_MARGIN or \
            np.linalg.norm(problem.goal_residual(x0)) > problem.ftol:
        return None
    f0, grad = problem.objective(x0)
    a = problem.goal_jac(x0)
    try:
        multipliers = np.linalg.solve(a @ a.T, a @ grad)
    except np.linalg.LinAlgError:
        return None
    step = -(grad - a.T @ multipliers)
    # A line search as SLSQP's: shorten the step until the objective does not increase (half
    # the step first: from this start the full one overshoots in most cases).
    for alpha in (0.5, 1.0, 0.25, 0.125):
        x1 = x0 + alpha * step
        f1, _ = problem.objective(x1)
        if f1 <= f0:
            break
    if abs(f1 - f0) >= problem.ftol or np.min(problem.limits(x1)) < 0.0 or \
            not problem.feasible(x1, hard_tangent):
        return None        # it would move further: let SLSQP do it
    return x1 if f1 <= f0 else x0


def _run(problem: _Problem, x0, hard_tangent: bool, extra_m: float = 0.0,
         maxiter: int = 200):
    """One SLSQP program from x0: (x, feasible). Not started when the budget is spent."""
    if problem.budget.spent():
        return x0, False
    if problem.opts.obstacles and not problem.exact_obstacles:
        problem.linearize_obstacles(x0, extra_m)
    problem._extra = extra_m
    problem._key = None
    res = minimize(problem.objective, x0, jac=True, method="SLSQP",
                   constraints=problem.constraints(hard_tangent),
                   options={"maxiter": maxiter, "ftol": problem.ftol}, callback=problem.budget)
    return res.x, problem.feasible(res.x, hard_tangent)


def solve(goal: Goal, robot: RobotModel, options: SolverOptions | None = None) -> Solution:
    """A reference shape whose end effector reaches the goal (options None: the defaults).
    Never raises on bad input."""
    t0 = time.perf_counter()
    try:
        sol = _solve(goal, robot, SolverOptions() if options is None else options)
    except InvalidGoal as exc:
        sol = Solution(False, str(exc))
    except (ValueError, np.linalg.LinAlgError) as exc:   # numerical failure: say so, no raise
        sol = Solution(False, f"the solver failed: {exc}")
    sol.solve_ms = (time.perf_counter() - t0) * 1e3
    return sol


def _solve(goal: Goal, robot: RobotModel, opts: SolverOptions) -> Solution:
    if opts.balance not in BALANCE_MODES:
        raise InvalidGoal(f"balance must be one of {', '.join(BALANCE_MODES)}")
    budget = _Budget(opts.time_budget_ms)
    goal_cam = resolve_goal(goal, robot)
    base_T_cam = robot.base_T_cam
    goal_base = transform_points(base_T_cam, goal_cam)
    plane_n = plane_normal_base(robot) if goal.plane else None
    tangent_base = None
    if goal.tangent_camera is not None:
        t = np.asarray(goal.tangent_camera, float)
        if t.shape != (3,) or not np.all(np.isfinite(t)) or np.linalg.norm(t) < 1e-9:
            raise InvalidGoal("the tangent must be a non-zero direction of three finite numbers")
        if goal.tangent_weight is not None and not (np.isfinite(goal.tangent_weight)
                                                    and goal.tangent_weight >= 0):
            raise InvalidGoal("the tangent weight must be a non-negative number")
        tangent_base = base_T_cam[:3, :3] @ (t / np.linalg.norm(t))
    hard = tangent_base is not None and goal.tangent_weight is None
    problem = _Problem(robot, opts, goal_base, tangent_base, goal.tangent_weight, plane_n)
    problem.budget = budget
    # Spheres and boxes have closed-form distances: as cheap as the linearised planes, and the
    # program sees the obstacle as it is (no re-linearisation rounds).
    problem.exact_obstacles = bool(opts.obstacles) and all(
        o.primitive is not None for o in opts.obstacles)
    if opts.obstacles:
        problem.ftol = _FTOL_SEARCH
    # The search may use most of the budget; the rest is for the nearest shape if it fails.
    budget.phase(_SEARCH_SHARE)

    x_best = None
    plain = _plain_reason(problem, goal_base)
    if plain is not None:
        pass                      # nothing to search: straight to the nearest shape
    elif opts.obstacles:
        # Most goals are not blocked: solve without the obstacles first (fast) and keep that
        # shape if the whole backbone is clear; otherwise start the full program from it.
        free = _Problem(robot, dataclasses.replace(opts, obstacles=()), goal_base, tangent_base,
                        goal.tangent_weight, plane_n)
        free.budget = budget
        x_free = _first_feasible(free, _starts(free, goal_base), hard)
        if x_free is not None:
            dense = backbone_points(free.q(x_free), 80)
            if min_clearance(dense, opts.obstacles) >= opts.clearance_m:
                x_best = x_free
        starts = ([] if x_free is None else [x_free]) + _starts(problem, goal_base)
        if x_best is None:
            x_best = next((x for x in (_avoid(problem, x0, hard) for x0 in starts)
                           if x is not None), None)
        if x_best is None and not budget.spent():
            # The linearised planes can make a start's first program inconsistent; the exact
            # queries at every step are slower but see the obstacle as it is.
            problem.exact_obstacles = True
            x_best = next((x for x in (_avoid(problem, x0, hard, rounds=3) for x0 in starts)
                           if x is not None), None)
    else:
        x_best = _first_feasible(problem, _starts(problem, goal_base), hard)
    if x_best is not None:
        return _finish(problem, x_best, goal_cam, True, None)

    # Unreachable, or out of time: the nearest shape within the limits (and clear of the
    # obstacles), from the starts while the budget lasts.
    reason = plain
    if reason is None and not budget.ran_out:
        reason = _why_unreachable(problem, goal_base, hard)
    # Out of time in the search, or in the runs that would have told why: say that instead.
    gave_up = plain is None and budget.ran_out
    if gave_up:
        reason = (f"gave up after {budget.elapsed_ms():.0f} ms (the solver's time budget) "
                  "without finding a shape that reaches the goal"
                  + (" clear of the obstacles" if opts.obstacles else ""))
    budget.phase(1.0)
    problem.with_goal = False
    best_x, best_r = None, np.inf
    for x0 in _starts(problem, goal_base):
        x, _ = _run(problem, x0, False)
        r = np.linalg.norm(problem._eval(x)[-1, :3, 3] - goal_base)
        if np.all(problem.limits(x) >= -1e-9) and r < best_r and \
                (not opts.obstacles or problem.clear(x)):
            best_x, best_r = x, r
    if best_x is None:
        return Solution(False, reason, goal_camera_m=goal_cam, gave_up=gave_up)
    sol = _finish(problem, best_x, goal_cam, False, reason)
    sol.gave_up = gave_up
    sol.reason = f"{reason}; the nearest shape within the limits ends {sol.residual_mm:.1f} mm away"
    return sol


def _avoid(problem: _Problem, x0, hard: bool, rounds: int = 8):
    """Sequential convex approximation of the clearance: solve with the tangent planes at the
    current shape, move there, re-linearise; done when the dense backbone is clear. A margin
    grows when the samples are clear but the backbone dips between them."""
    x, extra = x0, 0.0
    for _ in range(rounds):
        if problem.budget.spent():
            return None
        x_new, ok = _run(problem, x, hard, extra)
        if not ok:
            return None
        if problem.clear(x_new):
            return _polish(problem, x_new, hard, extra)
        if not problem.exact_obstacles:
            problem.linearize_obstacles(x_new, extra)
        if np.all(problem.obstacle_margin(x_new) >= -1e-7):
            extra += 0.001
        x = x_new
    return None


def _polish(problem: _Problem, x, hard: bool, extra: float):
    """The shape x, found at the search's looser tolerance, refined at the strict one; x itself
    when that fails, takes more than _POLISH_MAXITER steps or the time is spent (it is within
    1e-5 m of the goal and 1e-7 of the limits). The refinement only balances the shape (the
    objective); a few shapes took 100 steps (150 ms) for it."""
    if problem.ftol <= _FTOL:
        return x
    loose, problem.ftol = problem.ftol, _FTOL
    try:
        x_fine, ok = _run(problem, x, hard, extra, maxiter=_POLISH_MAXITER)
    finally:
        problem.ftol = loose
    return x_fine if ok and problem.clear(x_fine) else x


def _plain_reason(problem: _Problem, goal_base) -> str | None:
    """Why the goal cannot be reached, when a glance shows it (no program to run), else None."""
    r = problem.robot
    opts = problem.opts
    reach = float(np.sum(r.length_max_m - opts.length_margin_m) if r.fixed_lengths_m is None
                  else np.sum(r.fixed_lengths_m))
    dist = float(np.linalg.norm(goal_base))
    if dist > reach:
        return (f"the goal is {dist * 1e3:.0f} mm from the robot's base, beyond its reach of "
                f"{reach * 1e3:.0f} mm")
    if goal_base[2] <= 0:
        return "the goal is above the robot's base (behind the mounting plane)"
    # Beyond what any shape within the length and bending limits reaches in the goal's
    # direction (a sound bound, core.amorph.reach_bound): most unreachable goals end here,
    # where proving them so by search took 15-90 ms.
    bound = reach_bound_for(r, opts.max_bend_rad, opts.length_margin_m)
    if bound is not None:
        polar = float(np.arccos(np.clip(goal_base[2] / dist, -1.0, 1.0)))
        limit = bound.bound_m(polar)
        if dist > limit + _BOUND_TOLERANCE_M:
            return (f"the goal is {dist * 1e3:.0f} mm from the robot's base at "
                    f"{np.rad2deg(polar):.0f} deg from its axis, beyond the {limit * 1e3:.0f} mm "
                    "that any shape within the length and bending limits reaches in that "
                    f"direction (bending at most {np.rad2deg(opts.max_bend_rad):.0f} deg per "
                    "section)")
    if opts.obstacles:
        d = min_clearance(goal_base[None, :], opts.obstacles)
        if d is not None and d < opts.clearance_m:
            return (f"the goal is {'inside' if d < 0 else 'too close to'} an obstacle "
                    f"(clearance {d * 1e3:.0f} mm, {opts.clearance_m * 1e3:.0f} mm required)")
    return None


def _why_unreachable(problem: _Problem, goal_base, hard: bool) -> str:
    """Why a goal that passed _plain_reason was not reached (runs programs to find out)."""
    r = problem.robot
    opts = problem.opts
    if opts.obstacles:
        free = _Problem(r, dataclasses.replace(opts, obstacles=()), goal_base, problem.tangent,
                        problem.tangent_weight, problem.plane_normal)
        free.budget = problem.budget
        if any(_run(free, x0, hard)[1] for x0 in _starts(free, goal_base)):
            return "the obstacles block every shape within the limits that reaches the goal"
    if r.reach is not None:
        unheld = dataclasses.replace(r, reach=None)
        free = _Problem(unheld, opts, goal_base, problem.tangent, problem.tangent_weight,
                        problem.plane_normal)
        free.budget = problem.budget
        if any(_run(free, x0, hard)[1] for x0 in _starts(free, goal_base)):
            return ("every shape that reaches the goal needs a section bent more than its "
                    "tendons can hold at its length (the tension that bends a section also "
                    "shortens it)")
    if hard:
        return "no shape within the length and bending limits reaches the goal with that tangent"
    return ("no shape within the length and bending limits reaches the goal "
            f"(bending at most {np.rad2deg(opts.max_bend_rad):.0f} deg per section)")


def _finish(problem: _Problem, x, goal_cam, reachable: bool, reason) -> Solution:
    robot, opts = problem.robot, problem.opts
    q = problem.q(x)
    lengths = robot.lengths_from_bend(q)
    poses = robot.cam_T_base @ chain_transforms(q)
    tips = poses[:, :3, 3]
    markers = tips + np.einsum("nij,nj->ni", poses[:, :3, :3], robot.marker_offset_m)
    feats = features_from_points(markers, robot.intrinsics)
    residual = float(np.linalg.norm(tips[-1] - goal_cam))
    px = float(np.linalg.norm(project(tips[-1], robot.intrinsics) - project(goal_cam,
                                                                             robot.intrinsics)))
    clearance = min_clearance(backbone_points(q, 80), opts.obstacles) if opts.obstacles else None
    warnings = robot.marker_view_problems(q)
    return Solution(reachable, reason, q, lengths, tips, feats, goal_cam, residual * 1e3, px,
                    None if clearance is None else clearance * 1e3, 0.0, warnings)
