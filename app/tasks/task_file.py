"""Task files (TOML): a world, ordered waypoints with gripper actions, and how success is judged.

    name = "cup stacking"
    [robot] / [camera] / [sim] / [controller]   # as in scenario files (all optional)
    [world]
    table_z_m = 0.40                            # table top below the robot base (m)
    [[world.cup]]                               # also [[world.measuring_cup]], [[world.pot]]
    name = "blue"; position_m = [0.09, 0.0, 0.40]; radius_top_m = 0.04; radius_bottom_m = 0.032
    height_m = 0.075; color_bgr = [190, 90, 30]
    [[world.drawer]]
    name = "drawer"; closed_handle_m = [...]; axis = [-1.0, 0.0, 0.0]; travel_m = 0.1
    [success]                                   # optional: without it, finishing succeeds
    kind = "stacked"                            # stacked | poured | drawer_opened
    stack = ["blue", "red", "orange"]           # stacked: bottom to top
    min_fraction = 0.9                          # poured: rice in the pot; drawer: of its travel
    [[waypoint]]
    name = "above red"
    goal_point_base_m = [-0.09, 0.0, 0.28]      # end-effector tip in the robot base frame, or
                                                # goal_point_m (camera frame), goal_pixel with
                                                # goal_depth_m or plane, arcs, tendon_lengths_m
    tangent_base = [0.0, 0.0, 1.0]              # end-effector axis (base frame), or tangent
                                                # (camera frame); tangent_weight: soft
    balance = "curvature"
    threshold_px = 3.0; threshold_mm = 3.0      # switch when every section is within these
    timeout_s = 20.0
    action = "close"                            # none | close | open | wait
    wait_s = 0.5                                # after the action (or the wait itself)
World coordinates are in the robot base frame (z down, along the robot's axis), metres.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from app.config import (
    ArcSpec,
    Config,
    ConfigError,
    build,
    config_from_dict,
    read_toml,
    resolve_paths,
    to_dict,
    validate,
)
from app.config.errors import require as _require
from app.config.reference import MAX_TANGENT_WEIGHT, TANGENT_WEIGHT_RANGE
from core.amorph import BALANCE_MODES

ACTIONS = ("none", "close", "open", "wait")
SUCCESS_KINDS = ("stacked", "poured", "drawer_opened")


@dataclass
class CupSpec:
    name: str
    position_m: list[float]
    radius_top_m: float
    radius_bottom_m: float
    height_m: float
    color_bgr: list[int] = field(default_factory=lambda: [180, 180, 180])
    rice: float = 0.0


@dataclass
class DrawerSpec:
    name: str
    closed_handle_m: list[float]
    axis: list[float]
    travel_m: float


@dataclass
class WorldSpec:
    table_z_m: float = 0.40
    capture_m: float = 0.012
    gripper_length_m: float = 0.03
    cup: list[CupSpec] = field(default_factory=list)
    measuring_cup: list[CupSpec] = field(default_factory=list)
    pot: list[CupSpec] = field(default_factory=list)
    drawer: list[DrawerSpec] = field(default_factory=list)


@dataclass
class SuccessSpec:
    kind: str
    stack: list[str] | None = None
    min_fraction: float = 0.9


@dataclass
class WaypointSpec:
    name: str
    goal_point_base_m: list[float] | None = None
    goal_point_m: list[float] | None = None
    goal_pixel: list[float] | None = None
    goal_depth_m: float | None = None
    plane: bool = False
    arcs: list[ArcSpec] | None = None
    tendon_lengths_m: list[list[float]] | None = None
    tangent_base: list[float] | None = None
    tangent: list[float] | None = None
    tangent_weight: float | None = None
    balance: str = "curvature"
    threshold_px: float = 3.0
    threshold_mm: float = 3.0
    timeout_s: float = 20.0
    action: str = "none"
    wait_s: float = 0.0


@dataclass
class TaskFile:
    name: str
    waypoint: list[WaypointSpec]
    world: WorldSpec = field(default_factory=WorldSpec)
    success: SuccessSpec | None = None      # None: the task succeeds by finishing its waypoints


@dataclass
class Task:
    spec: TaskFile
    config: Config
    source: Path | None = None


_CONFIG_SECTIONS = ("robot", "camera", "sim", "controller", "devices", "app", "record")


def parse_task(data: dict, source: Path | None = None) -> Task:
    config_part = {k: v for k, v in data.items() if k in _CONFIG_SECTIONS}
    task_part = {k: v for k, v in data.items() if k not in _CONFIG_SECTIONS}
    cfg = build(Config, config_part)
    if source is not None:
        resolve_paths(cfg, source.parent)
    cfg = validate(cfg, need_reference=False)
    spec = build(TaskFile, task_part)
    _check(spec, cfg.robot.sections, cfg.robot.values("tendons")[0])
    return Task(spec, cfg, source)


def task_to_json(task: Task) -> dict:
    """The task as JSON (its spec and its configuration), for a sweep's specification."""
    return {"spec": dataclasses.asdict(task.spec), "config": to_dict(task.config)}


def task_from_json(data: dict) -> Task:
    """task_to_json's task again (its paths already resolved; no source file)."""
    return Task(build(TaskFile, data["spec"]), config_from_dict(data["config"]), None)


def load_task(path: str | Path) -> Task:
    path = Path(path)
    return parse_task(read_toml(path), path)


def loads_task(text: str) -> Task:
    try:
        return parse_task(tomllib.loads(text))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML ({exc})") from exc


def _check(spec: TaskFile, sections: int, tendons: int = 3) -> None:
    w = spec.world
    names = [c.name for c in w.cup + w.measuring_cup + w.pot] + [d.name for d in w.drawer]
    _require(len(names) == len(set(names)), "world", "object names must be unique")
    for kind in ("cup", "measuring_cup", "pot"):
        for i, c in enumerate(getattr(w, kind)):
            key = f"world.{kind}[{i}]"
            _require(len(c.position_m) == 3, f"{key}.position_m", "must have 3 numbers")
            _require(0 < c.radius_bottom_m <= c.radius_top_m, f"{key}.radius_bottom_m",
                     "must be > 0 and at most radius_top_m")
            _require(c.height_m > 0, f"{key}.height_m", "must be > 0")
            _require(0 <= c.rice <= 1, f"{key}.rice", "must be in [0, 1]")
            _require(len(c.color_bgr) == 3, f"{key}.color_bgr", "must have 3 numbers")
    for i, d in enumerate(w.drawer):
        _require(len(d.closed_handle_m) == 3 and len(d.axis) == 3, f"world.drawer[{i}]",
                 "closed_handle_m and axis need 3 numbers")
        _require(d.travel_m > 0, f"world.drawer[{i}].travel_m", "must be > 0")
    s = spec.success
    if s is None:
        _require(len(spec.waypoint) > 0, "waypoint", "a task needs at least one [[waypoint]]")
        _check_waypoints(spec, sections, tendons)
        return
    _require(s.kind in SUCCESS_KINDS, "success.kind", f"must be one of {', '.join(SUCCESS_KINDS)}")
    if s.kind == "stacked":
        _require(s.stack is not None and len(s.stack) >= 2, "success.stack",
                 "needs at least two cup names, bottom first")
        for n in s.stack:
            _require(n in names, "success.stack", f"no cup named {n!r} in the world")
    elif s.kind == "poured":
        _require(len(w.pot) == 1 and len(w.measuring_cup) == 1, "world",
                 "a pouring task needs one measuring_cup and one pot")
    else:
        _require(len(w.drawer) == 1, "world", "a drawer task needs one drawer")
    _require(0 < s.min_fraction <= 1, "success.min_fraction", "must be in (0, 1]")
    _require(len(spec.waypoint) > 0, "waypoint", "a task needs at least one [[waypoint]]")
    _check_waypoints(spec, sections, tendons)


def _check_waypoints(spec: TaskFile, sections: int, tendons: int = 3) -> None:
    for i, wp in enumerate(spec.waypoint):
        key = f"waypoint[{i}]"
        _check_waypoint_shapes(wp, key, sections, tendons)
        goals = [g for g in ("goal_point_base_m", "goal_point_m", "goal_pixel", "arcs",
                             "tendon_lengths_m") if getattr(wp, g) is not None]
        _require(len(goals) == 1, key, "needs exactly one goal: goal_point_base_m, goal_point_m, "
                                       "goal_pixel, arcs or tendon_lengths_m")
        if wp.goal_pixel is not None:
            _require((wp.goal_depth_m is not None) != wp.plane, f"{key}.goal_pixel",
                     "needs either goal_depth_m or plane = true")
        _require(not (wp.tangent is not None and wp.tangent_base is not None), key,
                 "give tangent or tangent_base, not both")
        _require(wp.balance in BALANCE_MODES, f"{key}.balance",
                 f"must be one of {', '.join(BALANCE_MODES)}")
        _require(wp.action in ACTIONS, f"{key}.action", f"must be one of {', '.join(ACTIONS)}")
        _require(wp.threshold_px > 0 and wp.threshold_mm > 0, f"{key}.threshold_px",
                 "thresholds must be > 0")
        _require(0 < wp.timeout_s <= 600, f"{key}.timeout_s", "must be in (0, 600] s")
        _require(0 <= wp.wait_s <= 60, f"{key}.wait_s", "must be in [0, 60] s")


def _check_waypoint_shapes(wp: WaypointSpec, key: str, sections: int, tendons: int = 3
                           ) -> None:
    """Every vector of the right length, every number finite: the solver and the model take
    them as they are."""
    for name, size in (("goal_point_base_m", 3), ("goal_point_m", 3), ("goal_pixel", 2),
                       ("tangent_base", 3), ("tangent", 3)):
        value = getattr(wp, name)
        if value is not None:
            _require(len(value) == size, f"{key}.{name}", f"must have {size} numbers")
    for name in ("tangent_base", "tangent"):
        value = getattr(wp, name)
        if value is not None:
            _require(math.hypot(*value) > 1e-9, f"{key}.{name}", "must be a non-zero direction")
    if wp.goal_depth_m is not None:
        _require(wp.goal_depth_m > 0, f"{key}.goal_depth_m", "must be > 0")
    if wp.tangent_weight is not None:
        _require(0 <= wp.tangent_weight <= MAX_TANGENT_WEIGHT, f"{key}.tangent_weight",
                 TANGENT_WEIGHT_RANGE)
    if wp.tendon_lengths_m is not None:
        _require(len(wp.tendon_lengths_m) == sections
                 and all(len(row) == tendons for row in wp.tendon_lengths_m),
                 f"{key}.tendon_lengths_m", f"needs {sections} lists of {tendons} lengths (one "
                 "per tendon of each section)")
    if wp.arcs is not None:
        _require(len(wp.arcs) == sections, f"{key}.arcs", f"needs one arc per section "
                 f"({sections})")
        for j, arc in enumerate(wp.arcs):
            _require(arc.length_m > 0, f"{key}.arcs[{j}].length_m", "must be > 0")
            _require(arc.curvature_per_m >= 0, f"{key}.arcs[{j}].curvature_per_m",
                     "must be >= 0")
