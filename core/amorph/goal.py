"""The solver's inputs and answer: a goal for the end effector (a 3-D point, or a pixel with a
depth or the robot's plane), the options, the Solution; and a goal resolved to a point in the
robot's base frame."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.camera_model import deproject
from core.obstacles import Obstacle
from core.pcc import arc_from_bend
from core.robot_model import RobotModel

BALANCE_MODES = ("curvature", "length", "none")
# What an operator's click may cost: a preview within about 50 ms, even behind an obstacle.
INTERACTIVE_BUDGET_MS = 40.0


@dataclass(frozen=True)
class Goal:
    """Exactly one of point_camera_m or pixel. A pixel needs depth_m (Z in the camera frame) or
    plane = True (its ray meets the robot's plane). tangent_camera: desired end-effector axis
    direction in the camera frame; tangent_weight None makes it a hard constraint."""

    point_camera_m: tuple | None = None
    pixel: tuple | None = None
    depth_m: float | None = None
    plane: bool = False
    tangent_camera: tuple | None = None
    tangent_weight: float | None = None


@dataclass(frozen=True)
class SolverOptions:
    balance: str = "curvature"
    warm_start_bend: np.ndarray | None = None
    warm_weight: float = 0.0
    max_bend_rad: float = np.deg2rad(90.0)
    clearance_m: float = 0.035
    obstacles: tuple[Obstacle, ...] = ()     # in the robot base frame
    length_margin_m: float = 0.001
    samples_per_section: int = 16
    time_budget_ms: float | None = None      # None: no limit


@dataclass
class Solution:
    reachable: bool
    reason: str | None
    bend: np.ndarray | None = None                 # (N, 3)
    tendon_lengths_m: np.ndarray | None = None     # (N, 3)
    tips_camera_m: np.ndarray | None = None        # (N, 3) backbone tips
    features: np.ndarray | None = None             # (N, 3) [u, v, log Z] of the markers
    goal_camera_m: np.ndarray | None = None
    residual_mm: float = float("nan")
    residual_px: float = float("nan")
    clearance_mm: float | None = None
    solve_ms: float = 0.0
    warnings: list[str] = field(default_factory=list)
    gave_up: bool = False                          # the time budget ran out first

    @property
    def arcs(self) -> list[dict]:
        if self.bend is None:
            return []
        s, kappa, phi = arc_from_bend(self.bend)
        return [{"length_m": float(a), "curvature_per_m": float(b),
                 "direction_deg": float(np.rad2deg(c))} for a, b, c in zip(s, kappa, phi,
                                                                           strict=True)]

    def to_json(self) -> dict:
        def listify(a):
            return None if a is None else np.asarray(a, float).tolist()

        def num(v):
            return None if v is None or not np.isfinite(v) else float(v)

        return {"reachable": self.reachable, "reason": self.reason, "arcs": self.arcs,
                "tips_camera_m": listify(self.tips_camera_m), "features": listify(self.features),
                "tendon_lengths_m": listify(self.tendon_lengths_m),
                "goal_camera_m": listify(self.goal_camera_m),
                "residual_mm": num(self.residual_mm), "residual_px": num(self.residual_px),
                "clearance_mm": num(self.clearance_mm), "solve_ms": float(self.solve_ms),
                "warnings": list(self.warnings), "gave_up": self.gave_up}


class InvalidGoal(ValueError):
    pass




# ---------------------------------------------------------------- goals


def plane_normal_base(robot: RobotModel) -> np.ndarray:
    """Unit normal (base frame) of the robot's plane: contains the base z axis, faces the camera."""
    view = robot.base_T_cam[:3, 2]            # camera optical axis, in base coordinates
    n = view - view[2] * np.array([0.0, 0.0, 1.0])
    norm = np.linalg.norm(n)
    if norm < 1e-6:
        raise InvalidGoal("the camera looks along the robot's axis: the robot's plane is "
                          "undefined, give a depth instead of plane mode")
    return n / norm


def resolve_goal(goal: Goal, robot: RobotModel) -> np.ndarray:
    """The goal as a 3-D point in the camera frame; raises InvalidGoal with the reason."""
    intr = robot.intrinsics
    given = [goal.point_camera_m is not None, goal.pixel is not None]
    if sum(given) != 1:
        raise InvalidGoal("give exactly one goal: a 3-D point or a pixel")
    if goal.point_camera_m is not None:
        p = np.asarray(goal.point_camera_m, float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise InvalidGoal("the goal point must be three finite numbers (m)")
        if p[2] <= 0:
            raise InvalidGoal(f"the goal point is behind the camera (Z = {p[2]:.3f} m)")
        return p
    uv = np.asarray(goal.pixel, float)
    if uv.shape != (2,) or not np.all(np.isfinite(uv)):
        raise InvalidGoal("the goal pixel must be two finite numbers")
    if not intr.contains(uv):
        raise InvalidGoal(f"the goal pixel ({uv[0]:.1f}, {uv[1]:.1f}) is outside the "
                          f"{intr.width}x{intr.height} image")
    if goal.plane == (goal.depth_m is not None):
        raise InvalidGoal("a goal pixel needs either a depth or plane mode (not both)")
    if goal.depth_m is not None:
        z = float(goal.depth_m)
        if not np.isfinite(z) or z <= 0:
            raise InvalidGoal(f"the goal depth must be a positive number of metres, got {z}")
        return deproject(uv, z, intr)
    n = plane_normal_base(robot)
    cam_T_base = robot.cam_T_base
    n_cam = cam_T_base[:3, :3] @ n
    origin_cam = cam_T_base[:3, 3]
    ray = np.array([(uv[0] - intr.cx) / intr.fx, (uv[1] - intr.cy) / intr.fy, 1.0])
    denom = n_cam @ ray
    if abs(denom) < 1e-9:
        raise InvalidGoal("the pixel's ray runs parallel to the robot's plane")
    t = (n_cam @ origin_cam) / denom
    if t <= 0:
        raise InvalidGoal("the pixel's ray meets the robot's plane behind the camera")
    return ray * t


# ---------------------------------------------------------------- the program


