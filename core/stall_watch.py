"""Noticing a reference the robot cannot reach: the servo error has stopped falling while it is
still above the settle thresholds. Pure logic on the loop's features; the loop asks it every
cycle it servos, and holds when it says so."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StallSettings:
    timeout_s: float = 4.0          # the error has not fallen this long: stalled
    progress: float = 0.05          # falling means: 5 % below the best so far
    settle_px: float = 3.0          # below both in every section: settled, not stalled
    settle_mm: float = 3.0


def section_errors(features: np.ndarray, reference: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per section: pixel error (N,) and depth error (N,) in mm, features [u, v, log Z]."""
    duv = np.linalg.norm(features[:, :2] - reference[:, :2], axis=1)
    dz = np.abs(np.exp(features[:, 2]) - np.exp(reference[:, 2])) * 1e3
    return duv, dz


class StallWatch:
    def __init__(self, settings: StallSettings = StallSettings()):
        self.settings = settings
        self.reset()

    def reset(self) -> None:
        self._best = np.inf
        self._since_s: float | None = None

    def update(self, time_s: float, features: np.ndarray, reference: np.ndarray) -> bool:
        """True when the error has not fallen for timeout_s while some section is unsettled."""
        s = self.settings
        duv, dz = section_errors(features, reference)
        if not np.any(self._unsettled(duv, dz)):
            self._best, self._since_s = np.inf, time_s      # settled: nothing to watch
            return False
        error = float(np.sum(duv) + np.sum(dz))            # px + mm: both in the same scale
        if self._since_s is None or error < (1.0 - s.progress) * self._best:
            self._best, self._since_s = error, time_s
            return False
        return time_s - self._since_s > s.timeout_s

    def unsettled(self, features: np.ndarray, reference: np.ndarray) -> np.ndarray:
        """(N,) bool: sections not within the settle thresholds."""
        return self._unsettled(*section_errors(features, reference))

    def _unsettled(self, duv: np.ndarray, dz: np.ndarray) -> np.ndarray:
        return (duv >= self.settings.settle_px) | (dz >= self.settings.settle_mm)


def stall_cause(section: int, accepted_m: np.ndarray, estimated_m: np.ndarray,
                length_min_m, length_max_m, slack_m: float = 0.004) -> str | None:
    """Why section (0-based) may be stuck, from what the motors hold (N, T) and what the image
    shows (N, T): a tendon at its stop (the stops one number or (N, T)), or one the motor has
    paid out further than the image shows (slack); None if neither."""
    a, e = accepted_m[section], estimated_m[section]
    low = np.broadcast_to(length_min_m, np.shape(accepted_m))[section]
    high = np.broadcast_to(length_max_m, np.shape(accepted_m))[section]
    for j in range(len(a)):
        if a[j] <= low[j] + 1e-4 or a[j] >= high[j] - 1e-4:
            which = "shortest" if a[j] <= low[j] + 1e-4 else "longest"
            return f"its tendon {j + 1} is at its {which} stop ({a[j] * 1e3:.0f} mm)"
    j = int(np.argmax(a - e))
    if a[j] - e[j] > slack_m:
        return (f"its tendon {j + 1} is slack: the motor holds {a[j] * 1e3:.0f} mm, the image "
                f"shows {e[j] * 1e3:.0f} mm")
    return None


def stuck_section(unsettled: np.ndarray, causes: list[str | None]) -> int:
    """Which section to name (0-based): the base-most one with a cause, else the base-most
    unsettled one (a section's error moves every section beyond it, so the first is the one
    to look at)."""
    with_cause = [k for k, c in enumerate(causes) if c is not None]
    if with_cause:
        return with_cause[0]
    return int(np.flatnonzero(unsettled)[0]) if np.any(unsettled) else 0


def cannot_reach(stall: StallWatch, features: np.ndarray, reference: np.ndarray,
                 watched: np.ndarray, accepted_m: np.ndarray, estimated_m: np.ndarray,
                 length_min_m, length_max_m) -> str:
    """The out-of-reach fault in words: the section that is stuck (stuck_section of the
    watched sections' settle state and the causes), what the motors and the image show there,
    and for how long the error has not fallen."""
    n = len(reference)
    causes = [stall_cause(k, accepted_m, estimated_m, length_min_m, length_max_m)
              for k in range(n)]
    unsettled = np.zeros(n, bool)
    unsettled[watched] = stall.unsettled(features[watched], reference[watched])
    k = stuck_section(unsettled, causes)
    why = "" if causes[k] is None else f"{causes[k]}, and "
    return (f"section {k + 1} cannot reach its reference: {why}the error has not fallen for "
            f"{stall.settings.timeout_s:g} s")
