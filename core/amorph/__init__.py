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

Modules: goal (Goal, SolverOptions, Solution; a goal resolved to the base frame), problem (the
program and its gradients), solver (solve). Pure math: may import core only.
"""

from core.amorph.goal import (
    BALANCE_MODES,
    INTERACTIVE_BUDGET_MS,
    Goal,
    InvalidGoal,
    Solution,
    SolverOptions,
    plane_normal_base,
    resolve_goal,
)
from core.amorph.solver import solve

__all__ = ["BALANCE_MODES", "INTERACTIVE_BUDGET_MS", "Goal", "InvalidGoal", "Solution",
           "SolverOptions", "plane_normal_base", "resolve_goal", "solve"]
