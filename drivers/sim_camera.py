"""Simulated RGB-D camera: renders the true robot of a simulated plant at the clock's time."""

from __future__ import annotations

from collections.abc import Callable

from core.camera_model import Intrinsics
from drivers.interfaces import DeviceLifecycle, Frame
from drivers.sim_plant import SimPlant
from drivers.sim_render import SceneRenderer


class SimCamera(DeviceLifecycle):
    """Implements drivers.interfaces.Camera. `now` is the clock of the loop that reads it; the
    world is advanced to that time before each render. stop_after_frames simulates a camera that
    stops delivering (read then returns None)."""

    def __init__(self, world: SimPlant, renderer: SceneRenderer, now: Callable[[], float],
                 stop_after_frames: int | None = None):
        self._world = world
        self._renderer = renderer
        self._now = now
        self._frames = 0
        self.stop_after_frames = stop_after_frames

    @property
    def intrinsics(self) -> Intrinsics:
        return self._renderer.intr

    def read(self, timeout_s: float) -> Frame | None:
        if self.stop_after_frames is not None and self._frames >= self.stop_after_frames:
            return None
        t = self._now()
        self._world.advance_to(t)
        color, depth = self._renderer.render(
            self._world.backbone(self._renderer.params.sphere_spacing_m), self._world.objects)
        self._frames += 1
        return Frame(t, color, depth, self._renderer.params.depth_scale_m, self._renderer.intr)

