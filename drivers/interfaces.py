"""The interfaces hardware and simulated devices implement. The rest of the program sees only these.

A camera delivers timestamped colour + aligned depth frames with their intrinsics, or nothing in
time. A tendon actuator takes length setpoints and reports what it accepted.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from core.camera_model import Intrinsics


@dataclass(frozen=True)
class Frame:
    """One RGB-D frame. depth_raw is aligned to colour; depth_m = depth_raw * depth_scale_m and a
    raw value of 0 means "no depth" (RealSense z16 convention)."""

    timestamp_s: float          # capture time on the clock the control loop uses
    color_bgr: np.ndarray       # (H, W, 3) uint8
    depth_raw: np.ndarray       # (H, W) uint16
    depth_scale_m: float
    intrinsics: Intrinsics


@runtime_checkable
class Camera(Protocol):
    @property
    def intrinsics(self) -> Intrinsics: ...

    def read(self, timeout_s: float) -> Frame | None:
        """The newest frame, or None if none arrives within timeout_s."""
        ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class ActuatorReport:
    accepted_m: np.ndarray   # (N, 3) setpoint now in force
    clipped: bool            # the request was outside the length stops and was clipped
    rejected: bool           # the request was unusable (shape, NaN/inf): previous setpoint kept
    reason: str | None = None


@runtime_checkable
class TendonActuator(Protocol):
    @property
    def sections(self) -> int: ...

    def command(self, setpoint_m: np.ndarray) -> ActuatorReport:
        """Request tendon length setpoints (N, 3) in m, section-major, tendons at 90/210/330 deg."""
        ...

    def accepted(self) -> np.ndarray:
        """The setpoint now in force (N, 3)."""
        ...

    def hold(self) -> ActuatorReport:
        """Keep the tendons where they are now."""
        ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class GripperReport:
    closed: bool
    message: str


@runtime_checkable
class Gripper(Protocol):
    def command(self, closed: bool) -> GripperReport:
        """Close (True) or open (False) the gripper at the end effector."""
        ...

    @property
    def closed(self) -> bool: ...
