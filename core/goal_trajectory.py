"""A goal that moves in time: timed goal points, interpolated linearly between them, the first
held before it and the last held after it (`[reference] trajectory`)."""

from __future__ import annotations

import numpy as np


class GoalTrajectory:
    def __init__(self, times_s, points_m):
        """times_s (K,) non-decreasing, points_m (K, 3) in one frame (the camera's); K >= 1."""
        self.times_s = np.asarray(times_s, float).reshape(-1)
        self.points_m = np.asarray(points_m, float).reshape(-1, 3)
        if len(self.times_s) != len(self.points_m) or not len(self.times_s):
            raise ValueError("a trajectory needs as many times as points, at least one")
        if np.any(np.diff(self.times_s) < 0):
            raise ValueError("a trajectory's times must not decrease")

    @property
    def end_s(self) -> float:
        return float(self.times_s[-1])

    def at(self, t_s) -> np.ndarray:
        """The goal (3,) at time t_s, or (K, 3) at times t_s (K,)."""
        t = np.asarray(t_s, float)
        return np.stack([np.interp(t, self.times_s, self.points_m[:, k]) for k in range(3)],
                        axis=-1)
