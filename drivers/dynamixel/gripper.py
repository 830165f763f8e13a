"""A gripper driven by one Dynamixel X-series servo in position mode, on the tendon servos' bus.

command() writes one goal position and returns (a few bytes on the bus: it never waits for the
jaws); health() polls the present position and the hardware error status.
"""

from __future__ import annotations

from drivers.dynamixel.bus import (
    GOAL_POSITION,
    HARDWARE_ERROR_STATUS,
    OPERATING_MODE,
    POSITION_MODE,
    PRESENT_POSITION,
    TORQUE_ENABLE,
    DynamixelBus,
    describe_hardware_error,
)
from drivers.interfaces import DeviceError, DeviceLifecycle, GripperReport


class DynamixelGripper(DeviceLifecycle):
    """Implements drivers.interfaces.Gripper."""

    def __init__(self, bus: DynamixelBus, servo: int, open_position: int, closed_position: int):
        self.bus = bus
        self.servo = servo
        self.open_position = open_position
        self.closed_position = closed_position
        self._closed = False
        self._connected = False
        self._status: dict = {}                # what refresh() read last

    def connect(self) -> None:
        if self._connected:
            return
        self.bus.open()
        try:
            self.bus.ping(self.servo)
        except DeviceError as exc:
            raise DeviceError(f"gripper servo {self.servo} does not answer on "
                              f"{self.bus.port_name}: check its id, power and cable ({exc})") \
                from exc
        self.bus.write(self.servo, TORQUE_ENABLE, 0)
        self.bus.write(self.servo, OPERATING_MODE, POSITION_MODE)
        present = self.bus.read(self.servo, PRESENT_POSITION, signed=True)
        self._closed = (abs(present - self.closed_position) < abs(present - self.open_position))
        self.bus.write(self.servo, GOAL_POSITION, present)
        self.bus.write(self.servo, TORQUE_ENABLE, 1)
        self._connected = True

    @property
    def closed(self) -> bool:
        return self._closed

    def command(self, closed: bool) -> GripperReport:
        if not self._connected:
            raise DeviceError(f"gripper servo {self.servo}: not connected")
        goal = self.closed_position if closed else self.open_position
        self.bus.write(self.servo, GOAL_POSITION, goal)
        self._closed = bool(closed)
        return GripperReport(self._closed, "gripper closing" if closed else "gripper opening")

    def refresh(self) -> None:
        """Read the jaws' position and error status for health(): bus transfers, so call it
        from the thread that owns the bus between cycles (the control thread), never from the
        UI's (each transfer holds the bus lock that the tendon commands wait for)."""
        if not self._connected:
            return
        try:
            status = self.bus.read(self.servo, HARDWARE_ERROR_STATUS, tolerate_alert=True)
            present = self.bus.read(self.servo, PRESENT_POSITION, signed=True,
                                    tolerate_alert=True)
        except DeviceError as exc:
            self._status = {"gripper error": str(exc)}
            return
        self._status = {"gripper position": present,
                        "gripper error": describe_hardware_error(status) if status else "none"}

    def health(self) -> dict:
        """What the last refresh() read: no bus I/O here."""
        if not self._connected:
            return {"gripper": "not connected"}
        return {"gripper": "closed" if self._closed else "open", **self._status}

    def close(self) -> None:
        # The jaws keep their torque (a held object stays held); the bus belongs to the
        # tendon actuator, which closes it.
        self._connected = False
