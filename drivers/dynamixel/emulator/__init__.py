"""An emulator of Dynamixel X-series servos on a pseudo-terminal, as unkind as the hardware (wire
time, return delay, the USB adapter's latency timer, power cuts, the watchdog, a noisy line):
what the real drivers are tested against, and the bench of the digital twin
(drivers.dynamixel.twin). Written from the ROBOTIS e-Manual, never from the drivers; it imports
nothing of theirs."""

from drivers.dynamixel.emulator.bench import Bench
from drivers.dynamixel.emulator.bus import DynamixelEmulator
from drivers.dynamixel.emulator.protocol import crc16, packet, stuff, unstuff
from drivers.dynamixel.emulator.servo import (
    ADDR_FIRMWARE,
    ADDR_GOAL,
    ADDR_HW_ERROR,
    ADDR_ID,
    ADDR_MODE,
    ADDR_MODEL,
    ADDR_PRESENT,
    ADDR_PROFILE_VELOCITY,
    ADDR_RETURN_DELAY,
    ADDR_TORQUE,
    ADDR_WATCHDOG,
    ALERT,
    BROADCAST,
    ERR_ACCESS,
    ERR_CRC,
    ERR_DATA_RANGE,
    ERR_INSTRUCTION,
    HEADER,
    PING,
    READ,
    REBOOT,
    STATUS,
    SYNC_READ,
    SYNC_WRITE,
    TICKS_PER_TURN,
    WRITE,
    EmulatedServo,
)

__all__ = [
    "crc16",
    "packet",
    "stuff",
    "unstuff",
    "Bench",
    "DynamixelEmulator",
    "ADDR_FIRMWARE",
    "ADDR_GOAL",
    "ADDR_HW_ERROR",
    "ADDR_ID",
    "ADDR_MODE",
    "ADDR_MODEL",
    "ADDR_PRESENT",
    "ADDR_PROFILE_VELOCITY",
    "ADDR_RETURN_DELAY",
    "ADDR_TORQUE",
    "ADDR_WATCHDOG",
    "ALERT",
    "BROADCAST",
    "ERR_ACCESS",
    "ERR_CRC",
    "ERR_DATA_RANGE",
    "ERR_INSTRUCTION",
    "HEADER",
    "PING",
    "READ",
    "REBOOT",
    "STATUS",
    "SYNC_READ",
    "SYNC_WRITE",
    "WRITE",
    "EmulatedServo",
    "TICKS_PER_TURN",
]
