"""Goal previews: a goal solved (core.amorph, within the interactive time budget) into the
reference shape Start would servo to. Previews solved concurrently are kept in the order they
were asked for: a slow, older solve never replaces a newer preview; a refused goal disarms the
older preview."""

from __future__ import annotations

import dataclasses
import itertools
import threading

import numpy as np

from core.amorph import INTERACTIVE_BUDGET_MS, Goal, Solution, SolverOptions, solve
from core.robot_model import RobotModel


@dataclasses.dataclass(frozen=True)
class Preview:
    solution: Solution
    goal_pixel: tuple | None
    goal_camera_m: np.ndarray | None
    sequence: int = 0


class Previews:
    def __init__(self, model: RobotModel):
        self.model = model
        self._lock = threading.Lock()
        self._preview: Preview | None = None
        self._asked = itertools.count(1)

    @property
    def current(self) -> Preview | None:
        with self._lock:
            return self._preview

    def solve(self, goal: Goal, warm_start_bend: np.ndarray, goal_pixel=None,
              balance: str = "curvature") -> Preview:
        """Solve a goal from the shape warm_start_bend (N, 3); a reachable one becomes the
        preview unless a newer one already did, a refused one disarms the older preview."""
        sequence = next(self._asked)
        options = SolverOptions(balance=balance, warm_start_bend=warm_start_bend,
                                time_budget_ms=INTERACTIVE_BUDGET_MS)
        sol = solve(goal, self.model, options)
        preview = Preview(sol, goal_pixel, sol.goal_camera_m, sequence)
        with self._lock:
            if self._preview is None or self._preview.sequence < sequence:
                self._preview = preview if sol.reachable else None
        return preview

    def adopt(self, solution: Solution, goal_pixel=None) -> Preview:
        """A solution found elsewhere (Follow mode's) becomes the preview, as the newest."""
        preview = Preview(solution, goal_pixel, solution.goal_camera_m, next(self._asked))
        with self._lock:
            self._preview = preview     # a sequence taken now is newer than any preview stored
        return preview

    def clear(self) -> None:
        with self._lock:
            self._preview = None
