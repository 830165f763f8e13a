"""Simulated gripper: the twin of a servo gripper at the end effector, acting on the objects."""

from __future__ import annotations

from collections.abc import Callable

from drivers.interfaces import DeviceLifecycle, GripperReport
from drivers.sim.plant import SimPlant


class SimGripper(DeviceLifecycle):
    """Implements drivers.interfaces.Gripper on a simulated plant with objects."""

    def __init__(self, world: SimPlant, now: Callable[[], float]):
        if world.objects is None:
            raise ValueError("a simulated gripper needs a world with objects")
        self._world = world
        self._now = now

    @property
    def closed(self) -> bool:
        return self._world.objects.gripper_closed

    def command(self, closed: bool) -> GripperReport:
        self._world.advance_to(self._now())
        objects = self._world.objects
        objects.set_gripper_pose(self._world.true_tip_poses()[-1])
        message = objects.grip(bool(closed))
        return GripperReport(objects.gripper_closed, message)
