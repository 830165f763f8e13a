"""A headless run that follows `[reference] trajectory`: after every cycle the goal of the next
cycle's time (core.goal_trajectory) is solved and sent as a moving reference
(app.control.goal_follower, as the app's Follow mode does); one that cannot be reached is
skipped, the last reachable reference held, and the run goes on.

The tracking figures (metrics.json `tracking`), measured after the first `after_s` seconds over
the cycles whose goal could be reached: the end effector's error against the goal of that
moment, from the state estimate (the tip of the arcs fitted to the image) and, in simulation,
from the true tip (`truth_mean_mm`); the lag, the delay that best lines the tip's path up with
the goal's; and what was skipped.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from app.config import Config
from app.config.reference_shape import goal_and_options, goal_trajectory
from app.control.goal_follower import GoalFollower
from app.control.loop import CycleRecord
from core.amorph import INTERACTIVE_BUDGET_MS, Solution
from core.robot_model import RobotModel

AFTER_S = 2.0          # the tracking figures leave out the start (the "after 2 s")
MAX_LAG_S = 2.0
UNREACHABLE_LISTED = 10   # metrics.json lists at most this many spans of skipped goals


class TrajectoryCommander:
    """Sends the trajectory's goals to the loop: its on_cycle is a listener of the control
    thread (app.control.thread), called after every cycle."""

    def __init__(self, cfg: Config, model: RobotModel, submit, first: Solution,
                 wall_clock: bool = False):
        """first: the reference the run starts with (the first reachable point's). wall_clock:
        the goals are solved on the control thread between cycles of a real robot, within the
        interactive budget (a goal that needs longer is skipped); on the simulated clock a
        solve takes what it takes, and the run does not depend on how busy the machine is."""
        self.trajectory = goal_trajectory(cfg.reference)
        self.period_s = 1.0 / cfg.controller.rate_hz
        goal, options = goal_and_options(cfg.reference, model)
        if wall_clock:
            options = dataclasses.replace(options, time_budget_ms=INTERACTIVE_BUDGET_MS)
        self._goal = goal
        self.follower = GoalFollower(model, submit, options, first.bend)
        self.follower.restart_from(first)
        self.t0_s: float | None = None
        self.reached: list[bool] = []        # a cycle's goal could be reached (in cycle order)
        self._next_reached = True            # ... for the cycle to come
        self.spans: list[dict] = []          # runs of them: from, to, the goal, why
        self._held_last = False

    def on_cycle(self, rec: CycleRecord) -> None:
        if self.t0_s is None:
            self.t0_s = rec.time_s
        self.reached.append(self._next_reached)
        t = rec.time_s - self.t0_s + self.period_s
        if self._held_last:
            return                  # past the end: the last point is held, nothing to solve
        self._held_last = t > self.trajectory.end_s
        point = self.trajectory.at(t)
        followed = self.follower.follow(dataclasses.replace(
            self._goal, point_camera_m=tuple(float(v) for v in point)))
        self._next_reached = followed.sent
        if followed.skipped:
            span = self.spans[-1] if self.spans else None
            if span is not None and not self.reached[-1]:
                span["to_s"] = round(t, 6)
            else:
                self.spans.append({"from_s": round(t, 6), "to_s": round(t, 6),
                                   "goal_point_m": [float(v) for v in point],
                                   "why": followed.solution.reason})

    def reference_tips_camera(self) -> np.ndarray:
        """(N, 3) the backbone tips of the reference in force."""
        return self.follower.last.tips_camera_m

    def tracking(self, records: list[CycleRecord], model: RobotModel,
                 true_tips_camera=None) -> dict:
        """metrics.json's `tracking` (the module's docstring). true_tips_camera: (K, 3) the true
        end effector a record, in simulation."""
        times = np.array([r.time_s for r in records]) - (self.t0_s or 0.0)
        tips = np.array([model.tips_camera(r.estimated_lengths_m)[-1] for r in records])
        goals = self.trajectory.at(times)
        reached = np.array(self.reached[:len(records)], bool)
        kept = (times >= AFTER_S) & reached
        out = {"after_s": AFTER_S, "cycles": int(kept.sum()), "skipped": self.follower.skipped,
               "unreachable": self.spans[:UNREACHABLE_LISTED]}
        if not kept.any():
            return out | {"mean_mm": None, "p95_mm": None, "max_mm": None, "lag_s": None,
                          "truth_mean_mm": None}
        err = np.linalg.norm(tips - goals, axis=1)[kept] * 1e3
        lags = np.arange(0.0, MAX_LAG_S + 1e-9, self.period_s)
        lagged = [np.mean(np.linalg.norm(tips[kept] - self.trajectory.at(times[kept] - lag),
                                         axis=1)) for lag in lags]
        truth = None
        if true_tips_camera is not None:
            truth = float(np.mean(np.linalg.norm(
                np.asarray(true_tips_camera)[kept] - goals[kept], axis=1)) * 1e3)
        return out | {"mean_mm": float(err.mean()), "p95_mm": float(np.percentile(err, 95)),
                      "max_mm": float(err.max()), "lag_s": float(lags[int(np.argmin(lagged))]),
                      "truth_mean_mm": truth}
