"""Reference shapes from a goal for the end effector (the paper's AMoRPH step), in 3-D or in the
robot's plane.

Method. The unknowns are the bend coordinates q_k = (s_k, wx_k, wy_k) of every section (core.pcc),
in which tip positions are analytic and tendon lengths are linear.

1. A geometric start, as in the paper: the single circular arc that leaves the base tangent to
   its axis and ends at the goal is closed-form (core.state_estimation.bend_from_tip_point);
   cutting it into N equal arcs gives an exact N-section solution with equal curvature and equal
   lengths (chained twist-free, equal arcs in one plane are one arc).
2. A sequential quadratic program (scipy.optimize.minimize, SLSQP, analytic gradients) refines it:
   the end-effector tip equals the goal (equality); every tendon length stays inside the limits
   less a margin (linear inequalities); every bending angle stays below max_bend_rad (so the
   PUP model's tan(theta/2) stays far from its pole at pi); every backbone sample keeps
   clearance_m from every obstacle (trimesh proximity queries); an optional end-effector tangent
   as two equalities (hard) or a penalty (weighted). The objective balances curvature (spread of
   kappa_k) or arc length (spread of s_k), plus a small penalty on bending and, with a warm start,
   on the distance to the current shape.
3. Further starts (the warm start, a straight robot) are tried if one fails. If none reaches the
   goal, the same program without the goal equality minimises the distance to the goal, and that
   nearest shape is returned with reachable = False and the reason in words.
4. A time budget (time_budget_ms) bounds all of it: the runs stop where they are when it is spent
   and no further start is tried. Behind an obstacle the search gets most of it; what is left goes
   to the nearest clear shape. A solve that ran out says so (gave_up, and the reason).
In plane mode the bending vectors are restricted to the robot's plane (the plane through the
base axis facing the camera), so every section bends within it, as in the paper's image-plane
AMoRPH.

Nothing here raises on bad input: an invalid goal comes back as reachable = False with a reason.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from core.camera_model import deproject, features_from_points, project, transform_points
from core.obstacles import Obstacle, clearances, min_clearance
from core.pcc import arc_from_bend, backbone_points, chain_transforms
from core.robot_model import RobotModel
from core.shape_jacobian import (
    backbone_point_jacobians_bend,
    end_effector_angular_jacobian_bend,
    tip_position_jacobian_bend,
)
from core.state_estimation import bend_from_tip_point
from core.tendons import lengths_from_bend, lengths_from_bend_matrix

BALANCE_MODES = ("curvature", "length", "none")
_S_SCALE = 0.1          # m: variable scaling so that SLSQP sees unknowns of order one
_KAPPA_SCALE = 5.0      # 1/m
_LENGTH_SPREAD_SCALE = 0.05
_BEND_PENALTY = 1e-4     # a tie-breaker only: the balance objective must dominate
_GOAL_TOL_PER_FTOL = 100.0   # a shape reaches the goal within 100 x the stopping tolerance (m)
# SLSQP stopping tolerance: 1e-9 leaves the goal residual near 1e-9 m and the limits met to
# 1e-9; tighter only costs iterations on the flat directions of the balance objectives. Behind
# an obstacle the search stops at 1e-7 (a third of the p99 time), and the shape it finds is
# polished at 1e-9 from there (a few iterations).
_FTOL = 1e-9
_FTOL_SEARCH = 1e-7
_INACTIVE_MARGIN = 1e-3   # an inequality further than this from its bound is not active
_SEARCH_SHARE = 0.75     # of the time budget, for finding a shape that reaches the goal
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


class _Budget:
    """The solve's deadline, in phases: the search may use a fraction of the budget, the nearest
    shape the rest. Also SLSQP's callback: it stops a run when the phase's time is spent."""

    def __init__(self, budget_ms: float | None):
        self.start = time.perf_counter()
        self.total_s = np.inf if budget_ms is None else budget_ms / 1e3
        self.phase_end = self.start + self.total_s
        self.ran_out = False

    def phase(self, fraction: float) -> None:
        self.phase_end = self.start + fraction * self.total_s

    def spent(self) -> bool:
        if time.perf_counter() < self.phase_end:
            return False
        self.ran_out = True
        return True

    def elapsed_ms(self) -> float:
        return (time.perf_counter() - self.start) * 1e3

    def __call__(self, intermediate_result=None) -> None:
        if self.spent():
            raise StopIteration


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


class _Problem:
    """Objective and constraints in the scaled unknowns x, with q = (P x).reshape(N, 3)."""

    def __init__(self, robot: RobotModel, opts: SolverOptions, goal_base, tangent_base,
                 tangent_weight, plane_normal):
        self.robot, self.opts = robot, opts
        self.n = robot.sections
        self.goal = goal_base
        self.tangent = tangent_base
        self.tangent_weight = tangent_weight
        n = self.n
        if plane_normal is None:
            blocks = [np.diag([_S_SCALE, 1.0, 1.0])] * n
        else:
            e = np.cross([0.0, 0.0, 1.0], plane_normal)[:2]
            e /= np.linalg.norm(e)
            blocks = [np.array([[_S_SCALE, 0.0], [0.0, e[0]], [0.0, e[1]]])] * n
        self.P = _block_diag(blocks)                          # (3N, m)
        # P's columns are orthogonal (one per block row pattern), so its pseudo-inverse is P^T
        # with each row divided by that column's squared norm: least squares, x of a q.
        self._P_pinv = self.P.T / np.sum(self.P**2, axis=0)[:, None]
        self.plane_normal = plane_normal
        if plane_normal is not None:
            e3 = np.cross([0.0, 0.0, 1.0], plane_normal)
            self.goal_rows = np.stack([e3, [0.0, 0.0, 1.0]])  # in-plane components only
        else:
            self.goal_rows = np.eye(3)
        c = lengths_from_bend_matrix(robot.tendon_radius_m)   # l = C q per section
        self.L = _block_diag([c] * n) @ self.P                # l = L x
        if robot.reach is not None:     # what the tendons can hold: linear in l (core.reach)
            g, h = robot.reach.linear_rows(n)
            self._reach_rows, self._reach_offset = g @ self.L, h - opts.length_margin_m
        else:
            self._reach_rows, self._reach_offset = np.zeros((0, self.L.shape[1])), np.zeros(0)
        self.fractions = np.arange(1, opts.samples_per_section + 1) / opts.samples_per_section
        self._key = None
        self._planes = (np.zeros(0, int), np.zeros((0, 3)), np.zeros(0))
        self._extra = 0.0
        self.exact_obstacles = False   # True: query trimesh at every evaluation (slow, robust)
        self.with_goal = True
        self.budget = _Budget(None)
        self.ftol = _FTOL

    def q(self, x) -> np.ndarray:
        return (self.P @ x).reshape(self.n, 3)

    def x_of(self, q) -> np.ndarray:
        return self._P_pinv @ np.asarray(q, float).ravel()

    def _eval(self, x):
        """The tip poses at x (cached); the Jacobians are made when first asked for."""
        key = x.tobytes()
        if key != self._key:
            self._q_now = self.q(x)
            self._poses = chain_transforms(self._q_now)
            self._tip_jac_now = self._ang_jac_now = None
            self._obst = None
            self._key = key
        return self._poses

    @property
    def _tip_jac(self) -> np.ndarray:
        """d tip / dx at the last _eval."""
        if self._tip_jac_now is None:
            self._tip_jac_now = tip_position_jacobian_bend(self._q_now, self._poses) @ self.P
        return self._tip_jac_now

    @property
    def _ang_jac(self) -> np.ndarray:
        """d omega_tip / dx at the last _eval (the tangent's derivatives)."""
        if self._ang_jac_now is None:
            self._ang_jac_now = end_effector_angular_jacobian_bend(self._q_now) @ self.P
        return self._ang_jac_now

    def linearize_obstacles(self, x, extra_m: float = 0.0) -> None:
        """Query trimesh at the shape x and replace each nearby sample's clearance by the
        half-space beyond the tangent plane at its closest surface point (exact for the
        distance's first order; re-linearised by the caller until a dense check passes)."""
        q = self.q(x)
        pts, _ = backbone_point_jacobians_bend(q, self.fractions)
        horizon = self.opts.clearance_m + 0.05
        d, g = clearances(pts, self.opts.obstacles, horizon_m=horizon)
        near = d < horizon
        closest = pts - d[:, None] * g
        self._planes = (np.flatnonzero(near), g[near], np.sum(g[near] * closest[near], axis=1))
        self._extra = extra_m
        self._key = None

    def _obstacles(self, x):
        self._eval(x)
        if self._obst is None and self.exact_obstacles:
            pts, jac = backbone_point_jacobians_bend(self.q(x), self.fractions)
            d, g = clearances(pts, self.opts.obstacles, horizon_m=2 * self.opts.clearance_m)
            self._obst = (d - self.opts.clearance_m - self._extra,
                          np.einsum("mi,mij->mj", g, jac) @ self.P)
        if self._obst is None:
            idx, normals, offsets = self._planes
            pts, jac = backbone_point_jacobians_bend(self.q(x), self.fractions)
            if len(idx) == 0:   # nothing near: one inactive row keeps SLSQP's shapes fixed
                self._obst = (np.array([1.0]), np.zeros((1, self.P.shape[1])))
            else:
                value = np.sum(normals * pts[idx], axis=1) - offsets
                self._obst = (value - self.opts.clearance_m - self._extra,
                              np.einsum("mi,mij->mj", normals, jac[idx]) @ self.P)
        return self._obst

    # -- objective
    def objective(self, x):
        q = self.q(x)
        s, w = q[:, 0], q[:, 1:]
        theta2 = np.sum(w * w, axis=1)
        f = _BEND_PENALTY * np.sum(theta2)
        g_q = np.zeros_like(q)
        g_q[:, 1:] += 2 * _BEND_PENALTY * w
        mode = self.opts.balance
        if mode == "curvature" and self.n > 1:
            root = np.sqrt(theta2 + 1e-8)
            kappa = root / s
            dev = (kappa - kappa.mean()) / _KAPPA_SCALE**2
            f += np.sum((kappa - kappa.mean()) ** 2) / _KAPPA_SCALE**2
            g_q[:, 0] += 2 * dev * (-kappa / s)
            g_q[:, 1:] += (2 * dev / (root * s))[:, None] * w
        elif mode == "length" and self.n > 1:
            dev = s - s.mean()
            f += np.sum(dev**2) / _LENGTH_SPREAD_SCALE**2
            g_q[:, 0] += 2 * dev / _LENGTH_SPREAD_SCALE**2
        if self.opts.warm_start_bend is not None and self.opts.warm_weight > 0:
            scale = np.array([_S_SCALE, 1.0, 1.0])
            diff = (q - self.opts.warm_start_bend) / scale
            f += self.opts.warm_weight * np.sum(diff**2)
            g_q += 2 * self.opts.warm_weight * diff / scale
        grad = g_q.ravel() @ self.P
        if not self.with_goal:
            poses = self._eval(x)
            r = poses[-1, :3, 3] - self.goal
            f += np.sum(r**2) / 0.01**2
            grad = grad + 2 * r @ self._tip_jac / 0.01**2
        if self.tangent is not None and self.tangent_weight is not None:
            poses = self._eval(x)
            z = poses[-1, :3, 2]
            f += self.tangent_weight * (1 - z @ self.tangent)
            # d z = omega x z  =>  d(t . z) = t . (omega x z) = (z x t) . omega
            grad = grad - self.tangent_weight * np.cross(z, self.tangent) @ self._ang_jac
        return f, grad

    # -- constraints
    def goal_residual(self, x):
        return self.goal_rows @ (self._eval(x)[-1, :3, 3] - self.goal)

    def goal_jac(self, x):
        self._eval(x)
        return self.goal_rows @ self._tip_jac

    def tangent_eq(self, x):
        z = self._eval(x)[-1, :3, 2]
        return self._tangent_basis() @ z

    def tangent_eq_jac(self, x):
        z = self._eval(x)[-1, :3, 2]
        # d(u . z) = (z x u) . omega
        return np.stack([np.cross(z, u) @ self._ang_jac for u in self._tangent_basis()])

    def _tangent_basis(self):
        t = self.tangent
        a = np.array([1.0, 0.0, 0.0]) if abs(t[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        u1 = np.cross(t, a)
        u1 /= np.linalg.norm(u1)
        return np.stack([u1, np.cross(t, u1)])

    def tangent_side(self, x):
        return np.array([self._eval(x)[-1, :3, 2] @ self.tangent])

    def tangent_side_jac(self, x):
        z = self._eval(x)[-1, :3, 2]
        return (np.cross(z, self.tangent) @ self._ang_jac)[None, :]

    def limits(self, x):
        r = self.robot
        m = self.opts.length_margin_m
        l = self.L @ x
        q = self.q(x)
        bend = self.opts.max_bend_rad**2 - np.sum(q[:, 1:] ** 2, axis=1)
        return np.concatenate([l - (r.length_min_m + m), (r.length_max_m - m) - l, bend,
                               self._reach_rows @ x + self._reach_offset + self._gravity(x)])

    def limits_jac(self, x):
        q = self.q(x)
        bend_q = np.zeros((self.n, 3 * self.n))
        for k in range(self.n):
            bend_q[k, 3 * k + 1:3 * k + 3] = -2 * q[k, 1:]
        return np.vstack([self.L, -self.L, bend_q @ self.P,
                          self._reach_rows + self._gravity_jac(x)])

    def _gravity(self, x) -> np.ndarray:
        """What the weight takes from the reach margins (core.reach), (3N,) or (0,)."""
        reach = self.robot.reach
        if reach is None or not (reach.gravity_coupling_m_per_nm and reach.section_mass_kg):
            return np.zeros(len(self._reach_offset))
        return reach.gravity_terms_m((self.L @ x).reshape(self.n, 3),
                                     self.robot.tendon_radius_m).ravel()

    def _gravity_jac(self, x) -> np.ndarray:
        """Its Jacobian by central differences: a smooth term of a few forward kinematics, which
        SLSQP needs only to first order (the linear part of the margins is exact)."""
        base = self._gravity(x)
        if not base.size or not np.any(base):
            return np.zeros((len(base), len(x)))
        h = 1e-6
        cols = [(self._gravity(x + h * e) - self._gravity(x - h * e)) / (2 * h)
                for e in np.eye(len(x))]
        return np.stack(cols, axis=1)

    def obstacle_margin(self, x):
        return self._obstacles(x)[0]

    def obstacle_jac(self, x):
        return self._obstacles(x)[1]

    def constraints(self, hard_tangent: bool):
        cons = [{"type": "ineq", "fun": self.limits, "jac": self.limits_jac}]
        if self.with_goal:
            cons.append({"type": "eq", "fun": self.goal_residual, "jac": self.goal_jac})
        if hard_tangent:
            cons.append({"type": "eq", "fun": self.tangent_eq, "jac": self.tangent_eq_jac})
            cons.append({"type": "ineq", "fun": self.tangent_side, "jac": self.tangent_side_jac})
        if self.opts.obstacles:
            cons.append({"type": "ineq", "fun": self.obstacle_margin, "jac": self.obstacle_jac})
        return cons

    def feasible(self, x, hard_tangent: bool) -> bool:
        if np.any(self.limits(x) < -self.ftol):
            return False
        if self.with_goal and np.linalg.norm(self.goal_residual(x)) > \
                _GOAL_TOL_PER_FTOL * self.ftol:
            return False
        if hard_tangent and (np.linalg.norm(self.tangent_eq(x)) > 1e-6
                             or self.tangent_side(x)[0] <= 0):
            return False
        return not (self.opts.obstacles and np.any(self.obstacle_margin(x) < -1e-7))

    def clear(self, x) -> bool:
        """The whole backbone (densely sampled) keeps the clearance from every obstacle."""
        dense = backbone_points(self.q(x), 80)
        return min_clearance(dense, self.opts.obstacles) >= self.opts.clearance_m - 1e-6


def _block_diag(blocks):
    rows = sum(b.shape[0] for b in blocks)
    cols = sum(b.shape[1] for b in blocks)
    out = np.zeros((rows, cols))
    r = c = 0
    for b in blocks:
        out[r:r + b.shape[0], c:c + b.shape[1]] = b
        r, c = r + b.shape[0], c + b.shape[1]
    return out


def _starts(problem: _Problem, goal_base: np.ndarray) -> list[np.ndarray]:
    robot, n = problem.robot, problem.n
    starts = []
    arc = bend_from_tip_point(goal_base) if goal_base[2] > 0 else None
    if arc is not None and np.all(np.isfinite(arc)) and arc[0] > 0:
        starts.append(problem.x_of(np.tile(arc / n, (n, 1))))
    if problem.opts.warm_start_bend is not None:
        starts.append(problem.x_of(problem.opts.warm_start_bend))
    mid = 0.5 * (robot.length_min_m + robot.length_max_m)
    direction = goal_base[:2] / max(np.linalg.norm(goal_base[:2]), 1e-9)
    starts.append(problem.x_of(np.tile([mid, *(0.3 * direction)], (n, 1))))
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


def _run(problem: _Problem, x0, hard_tangent: bool, extra_m: float = 0.0):
    """One SLSQP program from x0: (x, feasible). Not started when the budget is spent."""
    if problem.budget.spent():
        return x0, False
    if problem.opts.obstacles and not problem.exact_obstacles:
        problem.linearize_obstacles(x0, extra_m)
    problem._extra = extra_m
    problem._key = None
    res = minimize(problem.objective, x0, jac=True, method="SLSQP",
                   constraints=problem.constraints(hard_tangent),
                   options={"maxiter": 200, "ftol": problem.ftol}, callback=problem.budget)
    return res.x, problem.feasible(res.x, hard_tangent)


def solve(goal: Goal, robot: RobotModel, options: SolverOptions = SolverOptions()) -> Solution:
    """A reference shape whose end effector reaches the goal. Never raises on bad input."""
    t0 = time.perf_counter()
    try:
        sol = _solve(goal, robot, options)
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
    when that fails or the time is spent (it is within 1e-5 m of the goal and 1e-7 of the
    limits)."""
    if problem.ftol <= _FTOL:
        return x
    loose, problem.ftol = problem.ftol, _FTOL
    try:
        x_fine, ok = _run(problem, x, hard, extra)
    finally:
        problem.ftol = loose
    return x_fine if ok and problem.clear(x_fine) else x


def _plain_reason(problem: _Problem, goal_base) -> str | None:
    """Why the goal cannot be reached, when a glance shows it (no program to run), else None."""
    r = problem.robot
    opts = problem.opts
    reach = r.sections * (r.length_max_m - opts.length_margin_m)
    dist = float(np.linalg.norm(goal_base))
    if dist > reach:
        return (f"the goal is {dist * 1e3:.0f} mm from the robot's base, beyond its reach of "
                f"{reach * 1e3:.0f} mm")
    if goal_base[2] <= 0:
        return "the goal is above the robot's base (behind the mounting plane)"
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
    lengths = lengths_from_bend(q, robot.tendon_radius_m)
    poses = robot.cam_T_base @ chain_transforms(q)
    tips = poses[:, :3, 3]
    m = np.asarray(robot.marker_offset_m, float)
    markers = tips + poses[:, :3, :3] @ m
    feats = features_from_points(markers, robot.intrinsics)
    residual = float(np.linalg.norm(tips[-1] - goal_cam))
    px = float(np.linalg.norm(project(tips[-1], robot.intrinsics) - project(goal_cam,
                                                                             robot.intrinsics)))
    clearance = min_clearance(backbone_points(q, 80), opts.obstacles) if opts.obstacles else None
    warnings = robot.marker_view_problems(q)
    return Solution(reachable, reason, q, lengths, tips, feats, goal_cam, residual * 1e3, px,
                    None if clearance is None else clearance * 1e3, 0.0, warnings)
