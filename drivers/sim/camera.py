"""Simulated RGB-D camera: renders the true robot of a simulated plant at the clock's time."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from core.camera_model import Intrinsics
from drivers.interfaces import DeviceLifecycle, Frame
from drivers.sim.plant import SimPlant
from drivers.sim.render import SceneRenderer


@dataclass(frozen=True)
class CameraTiming:
    """How a real camera's frames come late or not at all (all off by default).

    latency_s: capture to delivery; jitter_s: a further delay drawn uniformly in [0, jitter_s]
    per frame; drop_rate: the fraction of reads that get no frame in time. A frame cannot be
    captured before the plant's last step (the last command, one loop period ago at most):
    latency + jitter beyond that is cut to it."""

    latency_s: float = 0.0
    jitter_s: float = 0.0
    drop_rate: float = 0.0
    seed: int = 0


class SimCamera(DeviceLifecycle):
    """Implements drivers.interfaces.Camera. `now` is the clock of the loop that reads it; the
    world is advanced to the capture time (now, less the latency) before each render.
    stop_after_frames simulates a camera that stops delivering (read then returns None)."""

    def __init__(self, world: SimPlant, renderer: SceneRenderer, now: Callable[[], float],
                 stop_after_frames: int | None = None, timing: CameraTiming | None = None):
        self._world = world
        self._renderer = renderer
        self._now = now
        self._frames = 0
        self.stop_after_frames = stop_after_frames
        self.timing = CameraTiming() if timing is None else timing
        self._rng = np.random.default_rng(self.timing.seed + 7)
        self.dropped = 0
        self._taken: tuple | None = None    # (the frame capture() took, or None if dropped)

    @property
    def intrinsics(self) -> Intrinsics:
        return self._renderer.intr

    def health(self) -> dict:
        return {"frames dropped": self.dropped} if self.timing.drop_rate else {}

    def capture(self, t_s: float | None = None) -> None:
        """Take the frame the next read() delivers, now (t_s: the clock's time; None: now):
        the world advanced to its capture time, the scene rendered. A simulated clock's
        scheduler calls this before the cycle, so that the render is not counted in it
        (app.control.thread); a read() with no frame taken takes one itself."""
        frame = self._take(self._now() if t_s is None else t_s)
        with self._world.lock:
            self._taken = (frame,)

    def read(self, timeout_s: float) -> Frame | None:
        with self._world.lock:
            taken, self._taken = self._taken, None
        frame = taken[0] if taken is not None else self._take(self._now())
        if frame is not None:
            self._frames += 1
        return frame

    def _take(self, t: float) -> Frame | None:
        if self.stop_after_frames is not None and self._frames >= self.stop_after_frames:
            return None
        timing = self.timing
        if timing.drop_rate and self._rng.random() < timing.drop_rate:
            self.dropped += 1
            return None
        delay = timing.latency_s + (self._rng.uniform(0.0, timing.jitter_s)
                                    if timing.jitter_s else 0.0)
        with self._world.lock:
            captured = max(t - delay, self._world.time_s)
            self._world.advance_to(captured)
            backbone = self._world.backbone(self._renderer.params.sphere_spacing_m)
            color, depth = self._renderer.render(backbone, self._world.objects)
        return Frame(captured, color, depth, self._renderer.params.depth_scale_m,
                     self._renderer.intr)
