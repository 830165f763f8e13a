"""The interfaces hardware and simulated devices implement. The rest of the program sees only these.

A camera delivers timestamped colour + aligned depth frames with their intrinsics, or nothing in
time. A tendon actuator takes length setpoints and reports what it accepted and what it measured.
A gripper opens and closes without blocking. Every device has a lifecycle: `connect()` before
use, `close()` always (both idempotent; `with device:` does both), and a `health()` for the
operator's status panel. A device that fails raises DeviceError with a message that names it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from core.camera_model import Intrinsics


class DeviceError(RuntimeError):
    """A device failed (no answer, a hardware error, a reply that does not parse). The message
    names the device (a servo id, a camera serial) and what went wrong."""


class LatchedFault(DeviceError):
    """A device error that stays until the operator brings the device back
    (TendonActuator.recover): a servo's latched hardware error. Named even when the loop has
    faulted for another reason already: Recover is what ends it."""


class DeviceLifecycle:
    """connect/close as a context manager, for the drivers to inherit."""

    def connect(self) -> None:
        """Open the device; raises DeviceError naming what does not answer."""

    def close(self) -> None:
        """Release the device, leaving it safe. Idempotent."""

    def health(self) -> dict:
        """Figures for the status panel (str -> number or str)."""
        return {}

    def __enter__(self):
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        self.close()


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

    def connect(self) -> None: ...

    def read(self, timeout_s: float) -> Frame | None:
        """The newest frame, or None if none arrives within timeout_s."""
        ...

    def health(self) -> dict: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class ActuatorReport:
    accepted_m: np.ndarray   # (N, 3) setpoint now in force
    clipped: bool            # the request was outside the length stops and was clipped
    rejected: bool           # the request was unusable (shape, NaN/inf): previous setpoint kept
    reason: str | None = None
    measured_m: np.ndarray | None = None   # (N, 3) tendon lengths the device measured, if any
    held: bool = False       # refused because a Stop latched the actuator (no write; no fault)


STOPPED = "stopped: commands are refused until Start"


@runtime_checkable
class TendonActuator(Protocol):
    @property
    def sections(self) -> int: ...

    def connect(self) -> None: ...

    def command(self, setpoint_m: np.ndarray) -> ActuatorReport:
        """Request tendon length setpoints (N, 3) in m, section-major, tendons at 90/210/330 deg.
        Raises DeviceError when the device fails."""
        ...

    def accepted(self) -> np.ndarray:
        """The setpoint now in force (N, 3)."""
        ...

    def poll(self) -> ActuatorReport:
        """Read the device back without commanding, in every cycle that sends no command (so a
        fault shows while idle and a bus watchdog stays fed). Raises DeviceError."""
        ...

    def measured(self) -> np.ndarray | None:
        """The tendon lengths (N, 3) last measured by the device (None: it measures nothing)."""
        ...

    def hold(self) -> ActuatorReport:
        """Keep the tendons where they are now (for this cycle: the next command moves them
        again). Raises DeviceError when the device fails."""
        ...

    def latch(self) -> None:
        """The Stop's latch alone: every command() from now on is refused (ActuatorReport.held)
        until resume(). No I/O and no lock: it never waits, whatever the device is doing (the
        UI's Stop latches at once and leaves the hold to a thread that may wait for the bus)."""
        ...

    def stop(self, timeout_s: float | None = None) -> ActuatorReport:
        """Hold and latch: every command() from now on is refused (ActuatorReport.held) until
        resume(), so that no cycle's write can follow a Stop or a fault, whichever thread it
        comes from. The latch takes effect at once, the hold once the device is free: after
        timeout_s (None: no limit) of waiting for it, DeviceError. Thread-safe."""
        ...

    def resume(self) -> None:
        """Accept commands again (the operator's Start)."""
        ...

    def recover(self, servos: list[int] | None = None) -> str:
        """While stopped (latched): bring back the motors whose hardware error latched (a
        Dynamixel's overload: reboot, its settings and its turn restored); servos None: those
        in error now. The latch stays (Start is the operator's). What it did, in words;
        DeviceError when it could not or when not stopped."""
        ...

    def contradictions(self, estimated_m: np.ndarray) -> str | None:
        """What in the device's own account of the tendons (N, 3) contradicts an independent
        estimate of them (the camera's PCC fit), in words naming the motors, or None. The loop
        asks before its first command after every Start and refuses to move on an answer."""
        ...

    def health(self) -> dict: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class GripperReport:
    closed: bool
    message: str


@runtime_checkable
class Gripper(Protocol):
    def connect(self) -> None: ...

    def command(self, closed: bool) -> GripperReport:
        """Close (True) or open (False) the gripper at the end effector; returns at once."""
        ...

    @property
    def closed(self) -> bool: ...

    def health(self) -> dict: ...

    def close(self) -> None: ...
