"""The interface every simulated robot (plant) implements, so that one simulated camera, actuator
and gripper serve them all: drivers.sim.pcc_plant.PccPlant (PCC arcs) and
drivers.sim.cosserat_plant.CosseratPlant (a Cosserat rod)."""

from __future__ import annotations

import threading
from typing import Protocol

import numpy as np

from core.backbone import Backbone
from drivers.sim.pcc_plant import SimRobotParams


class SimPlant(Protocol):
    params: SimRobotParams      # sections, length stops, motor lag and speed, radius error
    lock: threading.RLock       # held by every method: another thread's hold acts between steps
    objects: object             # drivers.sim.objects.TaskObjects, or None
    time_s: float               # the plant's simulated time
    setpoint_m: np.ndarray      # (N, 3) the motors' setpoints

    motor_m: np.ndarray         # (N, 3) where the motors are now

    @property
    def lengths_m(self) -> np.ndarray:
        """(N, 3) the tendon lengths the motors hold now (the motors' after backlash)."""
        ...

    def reset(self, lengths_m: np.ndarray | None = None) -> None: ...

    def set_setpoint(self, setpoint_m: np.ndarray) -> None: ...

    def advance_to(self, time_s: float) -> None:
        """Integrate up to time_s (no-op if it is in the past)."""
        ...

    def true_tip_poses(self) -> np.ndarray:
        """(N, 4, 4) base_T_tip of the true shape (for the truth columns and the gripper)."""
        ...

    def backbone(self, spacing_m: float) -> Backbone:
        """The true shape for the renderer, points no more than spacing_m apart."""
        ...
