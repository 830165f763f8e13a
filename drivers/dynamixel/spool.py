"""Tendon length <-> servo position for tendons wound on spools.

    tick = zero_tick + direction * (length_at_zero_m - l) / spool_radius_m * 4096 / (2 pi)

Shortening a tendon winds its spool (direction +1: to higher ticks). zero_ticks are the
positions recorded with the robot straight at length_at_zero_m (`python -m app calibrate
tendons`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TICKS_PER_RAD = 4096 / (2 * np.pi)


@dataclass(frozen=True)
class SpoolCalibration:
    length_at_zero_m: float
    zero_ticks: np.ndarray        # (N, 3) int
    spool_radius_m: float
    directions: np.ndarray        # (N, 3) of +1 / -1

    def ticks(self, lengths_m: np.ndarray) -> np.ndarray:
        """Goal positions (N, 3) int for tendon lengths (N, 3) in m."""
        turns = (self.length_at_zero_m - np.asarray(lengths_m, float)) / self.spool_radius_m
        return np.rint(self.zero_ticks + self.directions * turns * TICKS_PER_RAD).astype(np.int64)

    def lengths(self, ticks: np.ndarray) -> np.ndarray:
        """Tendon lengths (N, 3) in m for positions (N, 3)."""
        rad = (np.asarray(ticks, float) - self.zero_ticks) * self.directions / TICKS_PER_RAD
        return self.length_at_zero_m - rad * self.spool_radius_m

    def tolerance_m(self) -> float:
        """One tick of tendon length: positions round to whole ticks."""
        return self.spool_radius_m / TICKS_PER_RAD
