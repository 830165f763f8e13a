"""A reference that moves: Follow mode in the app and a headless `[reference] trajectory` give
the loop a new reference shape each time the goal moves ("follow_reference"), with the tendon
lengths the solver found for it, and the loop keeps servoing without a Start per goal.

The lengths are what lets the servo keep up: their change since the last command is the
reference's own motion, fed forward to the law (core.servo.laws), so the tip lags a moving goal
by about a cycle's motion instead of speed / gain. A static reference (set_reference, a Start)
has no motion to feed forward, and neither has the first moving reference after one: the jump
to it is the feedback's, under the speed limit as always.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MovingReference:
    """One step of a moving reference: the features (N, 3) [u, v, log Z] to servo to and the
    tendon lengths (N, T) m of the shape they come from."""

    features: np.ndarray
    lengths_m: np.ndarray

    def problem(self, sections: int, lengths_shape: tuple) -> str | None:
        """Why the loop must refuse it (a shape or a value that is wrong), or None."""
        f = np.asarray(self.features, float)
        lengths = np.asarray(self.lengths_m, float)
        if f.shape != (sections, 3) or lengths.shape != tuple(lengths_shape):
            return (f"needs ({sections}, 3) features and {tuple(lengths_shape)} tendon lengths, "
                    f"got {f.shape} and {lengths.shape}")
        if not (np.all(np.isfinite(f)) and np.all(np.isfinite(lengths))):
            return "needs finite features and tendon lengths"
        return None


class Feedforward:
    """The reference's tendon lengths now and at the last command: their difference over the
    time step is the velocity fed forward (N, T) m/s."""

    def __init__(self):
        self._now: np.ndarray | None = None
        self._at_command: np.ndarray | None = None

    def clear(self) -> None:
        """A static reference: nothing moves."""
        self._now = self._at_command = None

    def move_to(self, lengths_m: np.ndarray) -> None:
        """The reference moved to these lengths (N, T)."""
        self._now = np.array(lengths_m, float)
        if self._at_command is None:
            self._at_command = self._now

    def restart(self) -> None:
        """A Start: the way to the reference in force is the feedback's."""
        self._at_command = self._now

    def velocity(self, dt_s: float) -> np.ndarray | None:
        """(N, T) m/s the reference moved since the last command, over dt_s; None if static."""
        if self._now is None or self._at_command is None or dt_s <= 0:
            return None
        return (self._now - self._at_command) / dt_s

    def commanded(self) -> None:
        """A command went out: the reference's motion so far is in it."""
        self._at_command = self._now
