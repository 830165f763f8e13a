"""Goals that come one after another (the app's Follow mode, a headless trajectory) become the
loop's reference at once: each is solved (core.amorph) warm from the last reference that was
reached and sent as a moving reference ("follow_reference", app.control.moving_reference). A
goal that cannot be reached keeps the last reachable reference and says why; nothing faults.

Thread-safe: goals may come from several threads (viser's callback pool while the operator
drags the gizmo). They are solved one at a time, and one that a newer goal overtook while it
waited is dropped unsolved: the reference follows the newest goal, never an older one after it.
"""

from __future__ import annotations

import dataclasses
import itertools
import threading
from collections.abc import Callable

import numpy as np

from app.control.moving_reference import MovingReference
from core.amorph import Goal, Solution, SolverOptions, solve
from core.robot_model import RobotModel


@dataclasses.dataclass(frozen=True)
class Followed:
    """What became of one goal: the solution (None: overtaken by a newer goal, not solved),
    and whether it was sent to the loop."""

    solution: Solution | None
    sent: bool

    @property
    def skipped(self) -> bool:
        return self.solution is not None and not self.sent


class GoalFollower:
    def __init__(self, model: RobotModel, submit: Callable[[str, object], None],
                 options: SolverOptions, warm_start_bend: np.ndarray | None = None):
        """submit: the loop's (or its thread's) submit; options: the solver's, for every goal
        (their warm start is replaced by the last reference); warm_start_bend (N, 3): the shape
        to solve the first goal from."""
        self.model = model
        self._submit = submit
        self._options = options
        self._lock = threading.Lock()            # one solve at a time
        self._asking = threading.Lock()          # ... and goals counted while one runs
        self._asked = itertools.count(1)
        self._newest = 0
        self.bend = None if warm_start_bend is None else np.array(warm_start_bend, float)
        self.last: Solution | None = None     # the last goal reached (the reference in force)
        self.skipped = 0                      # goals that could not be reached
        self.why: str | None = None           # why the newest goal was not reached, if not

    def follow(self, goal: Goal, options: SolverOptions | None = None) -> Followed:
        """Solve goal (with options, else the follower's) and, if it can be reached, send it
        to the loop."""
        with self._asking:
            asked = next(self._asked)
            self._newest = asked
        with self._lock:
            if asked != self._newest:
                return Followed(None, False)
            sol = solve(goal, self.model, dataclasses.replace(options or self._options,
                                                              warm_start_bend=self.bend))
            if not sol.reachable:
                self.skipped += 1
                self.why = sol.reason
                return Followed(sol, False)
            self._submit("follow_reference", MovingReference(sol.features, sol.tendon_lengths_m))
            self.bend, self.last, self.why = sol.bend, sol, None
            return Followed(sol, True)

    def restart_from(self, solution: Solution) -> None:
        """A reference set by other means (a preview's Start): the next goal is solved from it."""
        with self._lock:
            self.bend, self.last = np.array(solution.bend, float), solution
