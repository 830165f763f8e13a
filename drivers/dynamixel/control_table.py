"""The X-series control table (Protocol 2.0, the ROBOTIS e-Manual, XM430-W350): the addresses
and sizes the drivers read and write, the error bits in words, and the byte conversions."""

from __future__ import annotations

# Address, size in bytes.
MODEL_NUMBER = (0, 2)
FIRMWARE_VERSION = (6, 1)
OPERATING_MODE = (11, 1)         # EEPROM: writable only with torque off
TORQUE_ENABLE = (64, 1)
HARDWARE_ERROR_STATUS = (70, 1)
BUS_WATCHDOG = (98, 1)           # units of 20 ms; 0 off; reads 255 (-1) once it expired
PROFILE_VELOCITY = (112, 4)      # units of 0.229 rpm; 0: the fastest
GOAL_POSITION = (116, 4)
PRESENT_POSITION = (132, 4)
TICKS_PER_TURN = 4096
POSITION_MODE = 3
EXTENDED_POSITION_MODE = 4
WATCHDOG_UNIT_S = 0.02
WATCHDOG_EXPIRED = 255

MODEL_NAMES = {1020: "XM430-W350", 1030: "XM430-W210", 1060: "XL430-W250", 1120: "XM540-W270",
               1130: "XM540-W150", 1200: "XL330-M288", 1190: "XL330-M077", 1000: "XH430-W350"}

HARDWARE_ERROR_BITS = {0: "input voltage", 2: "overheating", 3: "motor encoder",
                       4: "electrical shock", 5: "overload"}
STATUS_ERRORS = {1: "result fail", 2: "instruction error", 3: "CRC error", 4: "data range error",
                 5: "data length error", 6: "data limit error", 7: "access error"}
ALERT_BIT = 0x80


def describe_hardware_error(status: int) -> str:
    bits = [name for bit, name in HARDWARE_ERROR_BITS.items() if status & (1 << bit)]
    return ", ".join(bits) if bits else f"status 0x{status:02x}"


def to_signed(value: int, size: int) -> int:
    bits = 8 * size
    return value - (1 << bits) if value >= 1 << (bits - 1) else value


def to_bytes(value: int, size: int) -> list[int]:
    return list(int(value & ((1 << (8 * size)) - 1)).to_bytes(size, "little"))
