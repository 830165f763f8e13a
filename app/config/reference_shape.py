"""The reference shape of a configuration: explicit (arcs, tendon lengths) or solved from a goal
by the reference-shape solver (core.amorph) with the configured options."""

from __future__ import annotations

import numpy as np

from app.config import Config, ConfigError, ReferenceConfig, reference_lengths_m
from app.config.obstacles_file import load_obstacles
from core.amorph import Goal, Solution, SolverOptions, solve
from core.amorph.goal import resolve_goal
from core.camera_model import transform_points
from core.goal_trajectory import GoalTrajectory
from core.robot_model import RobotModel


def goal_trajectory(ref: ReferenceConfig) -> GoalTrajectory | None:
    """A trajectory reference's timed goal points (camera frame), or None."""
    if ref.trajectory is None:
        return None
    return GoalTrajectory([p.t_s for p in ref.trajectory],
                          [p.goal_point_m for p in ref.trajectory])


def goal_and_options(ref: ReferenceConfig, model: RobotModel, warm_start_bend=None,
                     point_camera_m=None):
    """The solver's Goal and SolverOptions for a goal reference (a trajectory's: its first
    point, or point_camera_m (3,) when given)."""
    if point_camera_m is None and ref.trajectory is not None:
        point_camera_m = ref.trajectory[0].goal_point_m
    if point_camera_m is None:
        point_camera_m = ref.goal_point_m
    goal = Goal(
        point_camera_m=None if point_camera_m is None else tuple(point_camera_m),
        pixel=None if ref.goal_pixel is None else tuple(ref.goal_pixel),
        depth_m=ref.goal_depth_m, plane=ref.plane,
        tangent_camera=None if ref.tangent is None else tuple(ref.tangent),
        tangent_weight=ref.tangent_weight)
    try:
        obstacles = (() if ref.obstacles is None else
                     load_obstacles(ref.obstacles, model.base_T_cam))
    except ConfigError as exc:
        raise ConfigError(f"reference.obstacles: {exc}") from exc
    opts = SolverOptions(balance=ref.balance, warm_start_bend=warm_start_bend,
                         max_bend_rad=float(np.deg2rad(ref.max_bend_deg)),
                         clearance_m=ref.clearance_m, obstacles=obstacles)
    return goal, opts


def goal_and_obstacles_base(cfg: Config, model: RobotModel) -> tuple:
    """(the goal (3,) m or None, the obstacles) of cfg's reference, in the robot's base frame:
    what a run's record draws beside its shapes. An explicit shape has neither."""
    if cfg.reference is None or not cfg.reference.is_goal:
        return None, ()
    goal, opts = goal_and_options(cfg.reference, model)
    return transform_points(model.base_T_cam, resolve_goal(goal, model)), opts.obstacles


def solve_reference(cfg: Config, model: RobotModel) -> Solution:
    """The goal's reference shape; a trajectory's, of its first point that can be reached (the
    ones before it are skipped, as the run skips them), else of its first point."""
    goal, opts = goal_and_options(cfg.reference, model)
    sol = solve(goal, model, opts)
    for point in (cfg.reference.trajectory or [])[1:]:
        if sol.reachable:
            break
        goal, opts = goal_and_options(cfg.reference, model, point_camera_m=point.goal_point_m)
        reached = solve(goal, model, opts)
        if reached.reachable:
            return reached
    return sol


def reference_lengths(cfg: Config, model: RobotModel) -> np.ndarray:
    """Tendon lengths (N, 3) of the reference; a goal that cannot be reached is a ConfigError."""
    if cfg.reference is None:
        raise ConfigError("reference: required")
    if not cfg.reference.is_goal:
        lengths = reference_lengths_m(cfg)
        # Checked as the solver's shapes are: a marker the camera would not see at the reference
        # would end the run in a "marker lost" fault seconds after it started, and a shape the
        # tendons cannot hold would servo a motor into its stop.
        problems = model.shape_problems(lengths)
        if problems:
            raise ConfigError("reference: " + "; ".join(problems))
        return lengths
    sol = solve_reference(cfg, model)
    if not sol.reachable:
        raise ConfigError(f"reference: the goal cannot be reached: {sol.reason}")
    return sol.tendon_lengths_m
