"""The sequential quadratic program behind the solver: unknowns, objective, constraints and
their analytic gradients, in the bend coordinates of every section."""

from __future__ import annotations

import time

import numpy as np

from core.amorph.goal import SolverOptions
from core.obstacles import clearances, min_clearance
from core.pcc import backbone_points, chain_transforms
from core.robot_model import RobotModel
from core.shape_jacobian import (
    backbone_point_jacobians_bend,
    end_effector_angular_jacobian_bend,
    tip_position_jacobian_bend,
)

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
        # Sections of fixed length: their lengths are no unknowns, q = P x + q0 with q0 the
        # straight robot at its lengths (its s rows), P's length columns dropped.
        self.q0 = np.zeros(3 * n)
        if robot.fixed_lengths_m is not None:
            blocks = [b[:, 1:] for b in blocks]
            self.q0[0::3] = robot.fixed_lengths_m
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
        # Every tendon's part in every section it runs through (its own section's length
        # when routed per section) is bounded by that section's length range: l = L x.
        parts, where = robot.tendons.parts()
        self.L = parts @ self.P
        self._l0 = parts @ self.q0          # the parts are L x + l0
        self._part_min, self._part_max = robot.length_min_m[where], robot.length_max_m[where]
        if robot.reach is not None:     # what the tendons can hold: linear in l (core.reach)
            g, h = robot.reach.linear_rows(n)
            self._reach_rows = g @ self.L
            self._reach_offset = h - opts.length_margin_m + g @ self._l0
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
        return (self.P @ x + self.q0).reshape(self.n, 3)

    def x_of(self, q) -> np.ndarray:
        return self._P_pinv @ (np.asarray(q, float).ravel() - self.q0)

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
        m = self.opts.length_margin_m
        l = self.L @ x + self._l0
        q = self.q(x)
        bend = self.opts.max_bend_rad**2 - np.sum(q[:, 1:] ** 2, axis=1)
        return np.concatenate([l - (self._part_min + m), (self._part_max - m) - l, bend,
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
        return reach.gravity_terms_m((self.L @ x + self._l0).reshape(self.n, 3),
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


