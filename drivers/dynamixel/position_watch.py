"""Positions that contradict physics: a servo's reading that moved further since the last one
than the servo can turn in that time is not believed (a garbled reply that passed its CRC, or a
servo whose turn count a power cut reset)."""

from __future__ import annotations

import numpy as np

from drivers.dynamixel.turns import TICKS_PER_TURN

SLACK = 1.5          # the profile is a limit on the goal's motion, not on the horn's overshoot
NOISE_TICKS = 64     # encoder noise and the read's own timing


class PositionWatch:
    def __init__(self, max_speed_rpm: float):
        self.ticks_per_s = max_speed_rpm / 60.0 * TICKS_PER_TURN
        self._last: tuple | None = None

    def reset(self) -> None:
        self._last = None

    def check(self, present: np.ndarray, now_s: float, started_s: float | None = None):
        """None if present (N, 3) ticks is plausible after the last reading; else (index of
        the worst servo, its jump in ticks, the time since the last reading in s). now_s: when
        the reading came back; started_s: when it was asked for (default now_s).

        The servos sampled their positions somewhere between the two, so the time between two
        readings is at most this one's return less the last one's request: a reading whose
        return was stamped late (its thread descheduled, another thread holding the GIL) then
        does not make the servo look faster than it turns (seen under load: 184 ticks in a
        stamped 31 ms, at a 19 rpm profile)."""
        started_s = now_s if started_s is None else started_s
        last, self._last = self._last, (np.array(present), started_s)
        if last is None:
            return None
        dt = max(now_s - last[1], 0.0)
        jump = np.abs(np.asarray(present) - last[0])
        if np.max(jump) <= self.ticks_per_s * dt * SLACK + NOISE_TICKS:
            return None
        self._last = None
        return np.unravel_index(np.argmax(jump), jump.shape), int(np.max(jump)), dt
