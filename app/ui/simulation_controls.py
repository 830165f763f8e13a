"""The operator's controls of the simulated devices: reset the robot, change its parameters
and the camera's noise while it runs. Every change takes effect on the control thread, which owns
the simulated world, between two cycles; what takes long (a new noise) is made before."""

from __future__ import annotations

import dataclasses
import threading

from app.control.thread import ControlThread
from app.devices.sim import SimDevices


class SimulationControls:
    def __init__(self, sim: SimDevices, thread: ControlThread):
        self._sim = sim
        self._thread = thread
        params = sim.renderer.params
        self._noise_lock = threading.Lock()
        self._noise_wanted = {"image_noise_std": params.image_noise_std,
                              "depth_subpixel_std": params.depth_subpixel_std}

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
        """Change the camera's noise (image_noise_std, depth_subpixel_std). The new noise (~0.2 s
        of random numbers) is made here, on the caller's thread: the control thread only swaps
        it in between two cycles, so a slider never delays a cycle. Every setting is made from
        all the values asked for so far, and handed over in the order made: the last one wins."""
        renderer = self._sim.renderer
        with self._noise_lock:
            self._noise_wanted.update(changes)
            prepared = renderer.prepare_noise(**self._noise_wanted)
            self._thread.call_in_loop(lambda: renderer.apply_noise(prepared))
