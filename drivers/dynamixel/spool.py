"""Tendon length <-> servo position for tendons wound on spools.

    tick = zero_tick + direction * (length_at_zero_m - l) / spool_radius_m * 4096 / (2 pi)

Shortening a tendon winds its spool (direction +1: to higher ticks). zero_ticks are the
positions recorded with the robot straight, each tendon length_at_zero_m long (one number, or
(N, T) one a spool: a tendon routed from the base is as long as the sections it runs through;
`python -m app calibrate tendons`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TICKS_PER_RAD = 4096 / (2 * np.pi)


@dataclass(frozen=True)
class SpoolCalibration:
    length_at_zero_m: float | np.ndarray   # one number, or (N, T) one a spool
    zero_ticks: np.ndarray        # (N, T) int
    spool_radius_m: float
    directions: np.ndarray        # (N, T) of +1 / -1

    def ticks(self, lengths_m: np.ndarray) -> np.ndarray:
        """Goal positions (N, T) int for tendon lengths (N, T) in m."""
        turns = (self.length_at_zero_m - np.asarray(lengths_m, float)) / self.spool_radius_m
        return np.rint(self.zero_ticks + self.directions * turns * TICKS_PER_RAD).astype(np.int64)

    def lengths(self, ticks: np.ndarray) -> np.ndarray:
        """Tendon lengths (N, T) in m for positions (N, T)."""
        rad = (np.asarray(ticks, float) - self.zero_ticks) * self.directions / TICKS_PER_RAD
        return self.length_at_zero_m - rad * self.spool_radius_m

    def tolerance_m(self) -> float:
        """One tick of tendon length: positions round to whole ticks."""
        return self.spool_radius_m / TICKS_PER_RAD
