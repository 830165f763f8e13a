"""The second check of the spools' turns, where the camera and the actuator meet: before the
loop's first command after every Start, the tendon lengths the actuator reports are compared
with the camera's PCC estimate (TendonActuator.contradictions). A turn that the saved positions
unwrapped cleanly but wrongly (another robot's file, a horn turned a whole turn by hand) is a
tendon a whole spool circumference off: Start is refused, naming the servo.

While the robot is idle the check runs on every frame that shows every section, so the operator
sees the problem before pressing Start, and a misfit that passes (a marker misread) clears."""

from __future__ import annotations

import numpy as np


class TurnCheck:
    def __init__(self, enabled: bool = True):
        """enabled: False where the camera does not see the robot on the bus (a recording)."""
        self.enabled = enabled
        self.passed = not enabled
        self.problem: str | None = None

    def again(self) -> None:
        """At Start (the actuator may have set its servos up again): check before moving."""
        self.passed = not self.enabled

    def check(self, actuator, estimated_m: np.ndarray, every_section_seen: bool) -> str | None:
        """The problem in words, or None (also while it cannot be checked yet)."""
        if not self.passed and every_section_seen:
            self.problem = actuator.contradictions(estimated_m)
            self.passed = self.problem is None
        return self.problem
