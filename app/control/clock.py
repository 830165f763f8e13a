"""Clocks for the control loop: simulated (headless runs on simulated devices, tests) or wall
(devices, the app).

The loop code is the same; only who keeps time differs."""

from __future__ import annotations

import time


class SimClock:
    """Simulated time that advances only when the loop sleeps: runs as fast as the CPU allows."""

    real_time = False      # time stands still during a cycle

    def __init__(self, start_s: float = 0.0):
        self._t = start_s

    def now(self) -> float:
        return self._t

    def sleep_until(self, t_s: float) -> None:
        self._t = max(self._t, t_s)


class WallClock:
    """Monotonic wall time in seconds since construction."""

    real_time = True

    def __init__(self):
        self._t0 = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self._t0

    def sleep_until(self, t_s: float) -> None:
        delay = t_s - self.now()
        if delay > 0:
            time.sleep(delay)
