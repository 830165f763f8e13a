"""The current run's history for display: the feature trajectories drawn on the image and the
error series plotted (time, whole shape px, end effector px), from the running cycles in which
every marker was seen."""

from __future__ import annotations

import threading
from collections import deque

import numpy as np

from app.control.loop import CycleRecord, Mode
from core.metrics import error_norms


class DisplayHistory:
    def __init__(self, length: int = 600):
        self._lock = threading.Lock()
        self._trajectory: deque = deque(maxlen=length)
        self._errors: deque = deque(maxlen=length)
        self._started_s: float | None = None
        self._last_time = None

    def clear(self) -> None:
        """A new run starts."""
        with self._lock:
            self._trajectory.clear()
            self._errors.clear()
            self._started_s = None

    def add(self, rec: CycleRecord) -> tuple[list, np.ndarray]:
        """The trajectories and the error series (K, 3), with rec added if it is a new running
        cycle with every marker seen."""
        with self._lock:
            if rec.time_s != self._last_time and rec.mode is Mode.RUNNING \
                    and np.all(rec.visible):
                if self._started_s is None:
                    self._started_s = rec.time_s
                self._trajectory.append(rec.features.copy())
                if rec.reference is not None:
                    n = error_norms(rec.features[None], rec.reference)
                    self._errors.append((rec.time_s - self._started_s,
                                         float(n["config_px"][0]), float(n["task_px"][0])))
            self._last_time = rec.time_s
            return list(self._trajectory), np.array(self._errors)
