"""One emulated X-series servo (the e-Manual, XM430-W350): its control table, its motion at the
profile velocity, its watchdog, its power and turn count, and the horn's true angle against the
physical stops. drivers/dynamixel/emulator puts servos on the bus."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

HEADER = bytes([0xFF, 0xFF, 0xFD, 0x00])
PING, READ, WRITE, REBOOT, STATUS, SYNC_READ, SYNC_WRITE = 0x01, 0x02, 0x03, 0x08, 0x55, 0x82, 0x83
BROADCAST = 0xFE
ERR_CRC, ERR_DATA_RANGE, ERR_ACCESS, ERR_INSTRUCTION = 3, 4, 7, 2
ALERT = 0x80
ADDR_MODEL, ADDR_FIRMWARE, ADDR_ID, ADDR_RETURN_DELAY, ADDR_MODE = 0, 6, 7, 9, 11
ADDR_BAUD, ADDR_DRIVE_MODE, ADDR_SHUTDOWN = 8, 10, 63
ADDR_TEMPERATURE_LIMIT, ADDR_MAX_VOLTAGE, ADDR_MIN_VOLTAGE, ADDR_VELOCITY_LIMIT = 31, 32, 34, 44
# Baud Rate (8): its value -> bits per second (the e-Manual's table).
BAUD_RATES = {0: 9600, 1: 57600, 2: 115200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000,
              6: 4_000_000, 7: 4_500_000}
ADDR_TORQUE, ADDR_HW_ERROR, ADDR_WATCHDOG = 64, 70, 98
ADDR_PROFILE_VELOCITY, ADDR_GOAL, ADDR_PRESENT = 112, 116, 132
READ_ONLY = set(range(0, 7)) | {ADDR_HW_ERROR} | set(range(126, 147))
TICKS_PER_TURN = 4096
RAM_START = 64                     # addresses from here are RAM: lost at power-off
# After a Reboot instruction the firmware starts again and answers nothing meanwhile (the
# e-Manual gives no figure; a few hundred ms is what benches see, the LED blinking).
BOOT_S = 0.3


@dataclass
class EmulatedServo:
    servo_id: int
    model_number: int = 1020       # XM430-W350
    firmware: int = 52
    position: int = 0
    table: bytearray = field(default_factory=lambda: bytearray(256))
    goals: list = field(default_factory=list)     # (time_s, goal tick) each time the goal changes
    silent: bool = False
    horn_limits: tuple | None = None    # (min, max) true horn ticks: the physical stops
    violations: list = field(default_factory=list)   # (time_s, goal, horn target) beyond them
    return_delay_us: int = 500
    baudrate: int = 57600               # what its EEPROM holds at power-on (the factory's)
    _fpos: float = 0.0                  # the horn's true multi-turn angle (ticks)
    _turns_off: int = 0                 # true horn - present position: whole turns lost
    _last_rx_s: float = 0.0
    booting_until_s: float = 0.0        # time.monotonic() until which it is booting: silent

    def __post_init__(self):
        t = self.table
        t[ADDR_MODEL:ADDR_MODEL + 2] = self.model_number.to_bytes(2, "little")
        t[ADDR_FIRMWARE] = self.firmware
        t[ADDR_ID] = self.servo_id
        t[ADDR_RETURN_DELAY] = min(254, self.return_delay_us // 2)
        t[ADDR_MODE] = 3
        t[ADDR_BAUD] = next(k for k, v in BAUD_RATES.items() if v == self.baudrate)
        # The factory's limits and shutdown bits (XM430-W350): overheating, electrical shock
        # and overload shut the torque off.
        t[ADDR_SHUTDOWN] = 0x34
        t[ADDR_TEMPERATURE_LIMIT] = 80
        self.set(ADDR_MAX_VOLTAGE, 2, 160)
        self.set(ADDR_MIN_VOLTAGE, 2, 95)
        self.set(ADDR_VELOCITY_LIMIT, 4, 200)
        self._fpos = float(self.position)
        self.set(ADDR_PRESENT, 4, self.position)
        self.set(ADDR_GOAL, 4, self.position)
        self._last_rx_s = time.monotonic()

    @property
    def listens_at(self) -> int:
        """The baud rate it hears (EEPROM Baud Rate, 8): a packet at another is noise to it."""
        return BAUD_RATES.get(self.table[ADDR_BAUD], 57600)

    def hears(self, now_s: float, line_bps: int | None) -> bool:
        """A packet on the line at line_bps reaches its firmware: not while it boots after a
        reboot, nor at another baud rate than its own (noise to it)."""
        return now_s >= self.booting_until_s and self.listens_at == line_bps

    @property
    def horn(self) -> float:
        """The horn's true multi-turn angle in ticks, whatever the servo counts."""
        return self._fpos

    def _present(self) -> int:
        return int(round(self._fpos)) - self._turns_off

    def _lose_turns(self) -> None:
        """Present Position falls back to the single-turn angle; the horn stays where it is."""
        horn = int(round(self._fpos))
        self._turns_off = horn - horn % TICKS_PER_TURN
        self.set(ADDR_PRESENT, 4, self._present())

    def power_cycle(self) -> None:
        """Power off and on: RAM to its defaults, the turn count lost."""
        self.table[RAM_START:] = bytes(len(self.table) - RAM_START)
        self._lose_turns()
        self.set(ADDR_GOAL, 4, self._present())

    def reboot(self, now_s: float) -> None:
        """The Reboot instruction (the e-Manual): the firmware restarts as at power-on (RAM to
        its defaults: torque off, hardware error cleared, watchdog 0; Present Position back to
        the single-turn angle) and answers nothing for BOOT_S."""
        self.power_cycle()
        self.booting_until_s = now_s + BOOT_S

    def get(self, address: int, size: int, signed: bool = False) -> int:
        return int.from_bytes(self.table[address:address + size], "little", signed=signed)

    def set(self, address: int, size: int, value: int) -> None:
        self.table[address:address + size] = int(value & ((1 << 8 * size) - 1)).to_bytes(
            size, "little")

    @property
    def error_byte(self) -> int:
        return ALERT if self.table[ADDR_HW_ERROR] else 0

    def write(self, address: int, data: bytes, now_s: float) -> int:
        """Apply a write; the status error (0 if none)."""
        if address + len(data) > len(self.table):
            return ERR_DATA_RANGE
        span = set(range(address, address + len(data)))
        if span & READ_ONLY:
            return ERR_ACCESS
        if address < ADDR_TORQUE and self.table[ADDR_TORQUE]:
            return ERR_ACCESS            # EEPROM is locked while the torque is on
        if ADDR_TORQUE in span and self.table[ADDR_HW_ERROR] and data[ADDR_TORQUE - address]:
            return ERR_ACCESS            # no torque until a reboot clears the hardware error
        if ADDR_GOAL in span and self.get(ADDR_WATCHDOG, 1) == 0xFF:
            return ERR_DATA_RANGE        # an expired watchdog locks the goal until cleared
        if ADDR_WATCHDOG in span and data[ADDR_WATCHDOG - address] not in range(0, 128):
            return ERR_DATA_RANGE
        if ADDR_ID in span and data[ADDR_ID - address] > 252:
            return ERR_DATA_RANGE
        if ADDR_BAUD in span and data[ADDR_BAUD - address] not in BAUD_RATES:
            return ERR_DATA_RANGE
        before = self.get(ADDR_GOAL, 4, signed=True)
        mode_before = self.table[ADDR_MODE]
        self.table[address:address + len(data)] = data
        if ADDR_MODE in span and self.table[ADDR_MODE] != mode_before:
            self._lose_turns()           # the e-Manual: a mode change resets the turn count
        goal = self.get(ADDR_GOAL, 4, signed=True)
        if ADDR_GOAL in span and goal != before or ADDR_GOAL in span and not self.goals:
            self.goals.append((now_s, goal))
        if ADDR_GOAL in span or ADDR_TORQUE in span:
            self._check_stops(now_s)
        return 0

    def _check_stops(self, now_s: float) -> None:
        """A goal the horn would be driven to (torque on) beyond the physical stops is
        recorded. With the torque off a goal drives nothing: a servo that has just come back
        from a power cut takes the next goal harmlessly, until its torque is enabled."""
        if self.horn_limits is None or not self.table[ADDR_TORQUE]:
            return
        goal = self.get(ADDR_GOAL, 4, signed=True)
        target = goal + self._turns_off
        if not self.horn_limits[0] <= target <= self.horn_limits[1]:
            self.violations.append((now_s, goal, target))

    def advance(self, dt_s: float, now_s: float) -> None:
        watchdog = self.get(ADDR_WATCHDOG, 1)
        if 0 < watchdog < 0xFF and now_s - self._last_rx_s > watchdog * 0.02:
            self.set(ADDR_WATCHDOG, 1, 0xFF)          # expired: the servo stops where it is
            self.set(ADDR_GOAL, 4, self._present())
        if not self.table[ADDR_TORQUE]:
            return
        target = self.get(ADDR_GOAL, 4, signed=True) + self._turns_off
        v = self.get(ADDR_PROFILE_VELOCITY, 4)
        rpm = 0.229 * v if v else 46.0
        step = rpm / 60.0 * 4096 * dt_s
        delta = target - self._fpos
        self._fpos = (target if abs(delta) <= step
                      else self._fpos + step * (1 if delta > 0 else -1))
        self.set(ADDR_PRESENT, 4, self._present())

    def inject_hardware_error(self, bits: int = 0x20) -> None:
        """Overload by default: the servo drops its torque and flags every status."""
        self.table[ADDR_HW_ERROR] = bits
        self.table[ADDR_TORQUE] = 0
