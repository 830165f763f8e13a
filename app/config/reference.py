"""[reference]: the shape to servo to, given as arcs, tendon lengths or a goal for the
reference-shape solver; and the checks that tendon lengths lie within the stops."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.config.errors import ConfigError
from app.config.errors import require as _require
from core.amorph import BALANCE_MODES


@dataclass
class ArcSpec:
    length_m: float
    curvature_per_m: float
    direction_deg: float


@dataclass
class TrajectoryPoint:
    """One timed goal of a trajectory: the end effector's goal point (camera frame, m) at t_s
    seconds after the run starts."""

    t_s: float
    goal_point_m: list[float]


@dataclass
class ReferenceConfig:
    """One of: arcs, tendon_lengths_m, or a goal for the reference-shape solver (goal_point_m in
    the camera frame, or goal_pixel with goal_depth_m or plane = true, or a trajectory of timed
    goal points, followed without a stop: app.runs.trajectory_follow) with its options. A
    trajectory is a list of {t_s, goal_point_m} or a CSV file of them (columns t_s, x_m, y_m,
    z_m; relative to the scenario file), read when the scenario is loaded."""

    arcs: list[ArcSpec] | None = None
    tendon_lengths_m: list[list[float]] | None = None
    goal_point_m: list[float] | None = None
    goal_pixel: list[float] | None = None
    goal_depth_m: float | None = None
    trajectory: list[TrajectoryPoint] | str | None = None
    plane: bool = False
    balance: str = "curvature"
    tangent: list[float] | None = None
    tangent_weight: float | None = None     # none: the tangent is a hard constraint
    obstacles: str | None = None            # obstacle file, relative to the scenario file
    clearance_m: float = 0.035
    max_bend_deg: float = 90.0

    @property
    def is_goal(self) -> bool:
        return (self.goal_point_m is not None or self.goal_pixel is not None
                or self.trajectory is not None)



ONE_KIND = "give exactly one of arcs, tendon_lengths_m, goal_point_m, goal_pixel, trajectory"
# 1e300 broke the solver (a math domain error); 1e6 already holds the tangent as hard as no
# weight does.
MAX_TANGENT_WEIGHT = 1e6
TANGENT_WEIGHT_RANGE = (f"must be in [0, {MAX_TANGENT_WEIGHT:g}] (leave it out for a hard "
                        "tangent)")


def validate_goal(ref: ReferenceConfig) -> None:
    kinds = [n for n in ("arcs", "tendon_lengths_m", "goal_point_m", "goal_pixel", "trajectory")
             if getattr(ref, n) is not None]
    _require(len(kinds) == 1, "reference", ONE_KIND)
    if ref.trajectory is not None:
        _validate_trajectory(ref)
    elif ref.goal_point_m is not None:
        _require(len(ref.goal_point_m) == 3, "reference.goal_point_m", "must have 3 numbers")
        _require(ref.goal_depth_m is None and not ref.plane, "reference.goal_point_m",
                 "a 3-D goal takes no goal_depth_m or plane")
    else:
        _require(len(ref.goal_pixel) == 2, "reference.goal_pixel", "must have 2 numbers")
        _require((ref.goal_depth_m is not None) != ref.plane, "reference.goal_pixel",
                 "needs either goal_depth_m or plane = true")
        if ref.goal_depth_m is not None:
            _require(ref.goal_depth_m > 0, "reference.goal_depth_m", "must be > 0")
    _require(ref.balance in BALANCE_MODES, "reference.balance",
             f"must be one of {', '.join(BALANCE_MODES)}")
    if ref.tangent is not None:
        _require(len(ref.tangent) == 3 and np.linalg.norm(ref.tangent) > 0, "reference.tangent",
                 "must be a non-zero 3-vector")
    if ref.tangent_weight is not None:
        _require(0 <= ref.tangent_weight <= MAX_TANGENT_WEIGHT, "reference.tangent_weight",
                 TANGENT_WEIGHT_RANGE)
    _require(ref.clearance_m >= 0, "reference.clearance_m", "must be >= 0")
    _require(0 < ref.max_bend_deg < 180, "reference.max_bend_deg", "must be in (0, 180)")


def _validate_trajectory(ref: ReferenceConfig) -> None:
    points = ref.trajectory
    _require(isinstance(points, list) and len(points) > 0, "reference.trajectory",
             "needs at least one {t_s, goal_point_m} (a file is read when the scenario loads)")
    _require(ref.goal_depth_m is None and not ref.plane, "reference.trajectory",
             "takes 3-D goal points: no goal_depth_m or plane")
    last = 0.0
    for i, p in enumerate(points):
        key = f"reference.trajectory[{i}]"
        _require(len(p.goal_point_m) == 3, f"{key}.goal_point_m", "must have 3 numbers")
        _require(p.t_s >= last, f"{key}.t_s",
                 "must be >= 0 and not before the point ahead of it" if i else "must be >= 0")
        last = p.t_s


def check_lengths(lengths, robot, key: str, model=None) -> np.ndarray:
    """lengths as an (N, T) array; ConfigError naming key when a length is outside its
    tendon's stops (with tendons routed from the base, a shape whose parts leave a section's
    range) or the shape is wrong. robot: a RobotConfig (validated); model: its
    robot_geometry, when the caller has it already."""
    from app.config.robot_model import robot_geometry

    r = robot
    model = robot_geometry(r) if model is None else model
    t = model.tendons_per_section
    names = "[" + ", ".join(f"l{j + 1}" for j in range(t)) + "]"
    _require(len(lengths) == r.sections, key,
             f"needs one entry per section ({r.sections}), got {len(lengths)}")
    # Each entry's length first: numpy refuses a ragged list ([[], [0.1]]) with a ValueError.
    _require(all(isinstance(row, list | tuple) and len(row) == t for row in lengths), key,
             f"each entry must be {names}")
    try:
        arr = np.array(lengths, float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{key}: every length must be a number ({exc})") from exc
    _require(arr.shape == model.lengths_shape, key, f"each entry must be {names}")
    _require(bool(np.all(np.isfinite(arr))), key, "every length must be a finite number")
    tol = 1e-9
    low, high = model.stops_m()
    bad = np.argwhere((arr < low - tol) | (arr > high + tol))
    if len(bad):
        i, j = bad[0]
        raise ConfigError(
            f"{key}: section {i + 1} tendon {j + 1} length {arr[i, j]:.4f} m is outside the limits "
            f"[{low[i, j]:g}, {high[i, j]:g}] m")
    if r.routing != "per_section":
        problems = model.part_problems(model.bend_from_lengths(arr), tol)
        _require(not problems, key, "; ".join(problems))
    return arr


def reference_lengths_m(cfg) -> np.ndarray:
    """The reference as tendon lengths (N, T) by the model's tendon map, validated."""
    from app.config.robot_model import robot_geometry
    from core.pcc import bend_from_arc

    ref = cfg.reference
    if ref is None:
        raise ConfigError("reference: required")
    if ref.is_goal:
        raise ConfigError("reference: a goal needs the solver (app.config.reference_shape)")
    given = [name for name in ("arcs", "tendon_lengths_m") if getattr(ref, name) is not None]
    _require(len(given) == 1, "reference", ONE_KIND)
    if ref.tendon_lengths_m is not None:
        return check_lengths(ref.tendon_lengths_m, cfg.robot, "reference.tendon_lengths_m")
    arcs = ref.arcs
    _require(len(arcs) == cfg.robot.sections, "reference.arcs",
             f"needs one arc per section ({cfg.robot.sections}), got {len(arcs)}")
    for i, a in enumerate(arcs):
        _require(a.length_m > 0, f"reference.arcs[{i}].length_m", "must be > 0")
        _require(a.curvature_per_m >= 0, f"reference.arcs[{i}].curvature_per_m", "must be >= 0")
    bend = bend_from_arc(
        np.array([a.length_m for a in arcs]), np.array([a.curvature_per_m for a in arcs]),
        np.deg2rad([a.direction_deg for a in arcs]))
    model = robot_geometry(cfg.robot)
    return check_lengths(model.lengths_from_bend(bend).tolist(), cfg.robot, "reference.arcs",
                         model)
