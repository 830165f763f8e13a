"""The operator's controls of the simulated devices: reset the robot, change its parameters
and the camera's noise while it runs. Every change runs on the control thread, which owns the
simulated world, between two cycles."""

from __future__ import annotations

import dataclasses

from app.control.thread import ControlThread
from app.devices.sim import SimDevices


class SimulationControls:
    def __init__(self, sim: SimDevices, thread: ControlThread):
        self._sim = sim
        self._thread = thread

    def reset(self) -> None:
        self._thread.submit("stop")
        self._thread.call_in_loop(self._sim.plant.reset)

    def set_robot(self, **changes) -> None:
        """Change the simulated robot's parameters (drivers.sim.pcc_plant.SimRobotParams)."""
        plant = self._sim.plant

        def apply():
            plant.params = dataclasses.replace(plant.params, **changes)

        self._thread.call_in_loop(apply)

    def set_noise(self, **changes) -> None:
        renderer = self._sim.renderer
        self._thread.call_in_loop(lambda: renderer.set_noise(**changes))
