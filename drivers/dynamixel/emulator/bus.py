"""An emulator of Dynamixel X-series servos (Protocol 2.0) on a pseudo-terminal, so that the real
dynamixel-sdk and pyserial code paths run against real packets without hardware.

Written from the protocol, not from the SDK: header FF FF FD 00, id, length, instruction,
parameters, CRC-16 (polynomial 0x8005, no reflection, initial 0), byte stuffing FF FF FD ->
FF FF FD FD in the body. Instructions: ping, read, write, sync read, sync write, reboot. The
control table holds what the drivers use (model number, firmware, operating mode, torque,
hardware error status, bus watchdog, profile velocity, goal and present position); EEPROM
(addresses below 64) is writable only with torque off (access error otherwise), as on the
servos. Each servo moves its present position toward its goal at its profile velocity while
the torque is on. Faults to inject: a hardware error (alert bit in every status, torque off), a
servo or the whole bus that stops answering, corrupt replies. Every goal position a servo takes
is logged with its time, for the tests' checks of limits and speed.

As unkind as the hardware (the ROBOTIS e-Manual, XM430-W350), each part switchable per test,
the default a realistic bench (Bench: 1 Mbps, Return Delay Time 500 us, a 1 ms latency timer):
- wire time: 10 bits a byte at the bench's baud rate, both ways, one transfer at a time on the
  half-duplex bus; each servo answers after its Return Delay Time (address 9, 2 us units) and
  the servos of a sync read answer in turn;
- the USB adapter's latency timer: received bytes reach the host on its boundary (an FTDI's
  default is 16 ms, 1 ms once set);
- power: power_cycle(ids) resets RAM (torque off, goal = present, watchdog 0, hardware error
  cleared) and Present Position to the single-turn angle (0-4095, the absolute angle kept); a
  change of the operating mode resets the turn count likewise. The horn's true multi-turn angle
  is kept apart, and a goal that would drive it (torque on) beyond `horn_limits`, the physical
  stops, is recorded in `violations`;
- a noisy line: garbled reply bytes and lost replies at settable rates (a seeded generator).
"""

from __future__ import annotations

import heapq
import os
import random
import select
import termios
import threading
import time
import tty

from drivers.dynamixel.emulator.bench import Bench
from drivers.dynamixel.emulator.protocol import crc16, packet, unstuff
from drivers.dynamixel.emulator.servo import (
    ADDR_ID,
    ADDR_MODE,
    ADDR_PRESENT,
    ADDR_RETURN_DELAY,
    ADDR_TORQUE,
    BROADCAST,
    ERR_CRC,
    ERR_INSTRUCTION,
    HEADER,
    PING,
    READ,
    REBOOT,
    STATUS,
    SYNC_READ,
    SYNC_WRITE,
    WRITE,
    EmulatedServo,
)

_TERMIOS_BAUD = {getattr(termios, f"B{bps}"): bps
                 for bps in (9600, 57600, 115200, 1_000_000, 2_000_000, 3_000_000, 4_000_000)
                 if hasattr(termios, f"B{bps}")}


class DynamixelEmulator:
    """Servos on the slave side of a pty; `port` is the device path to give the driver."""

    def __init__(self, ids, positions=None, model_number: int = 1020,
                 bench: Bench | None = None, horn_limits: dict | None = None,
                 operating_mode: int = 3, baudrates: dict | None = None):
        """positions: {id: present position}; horn_limits: {id: (min, max) true horn ticks},
        the physical stops a goal must not pass (recorded in `violations`); operating_mode:
        what EEPROM holds (3, position, as the servos ship; 4, extended position, as a bench
        that has run keeps it); baudrates: {id: bps} of servos whose EEPROM holds another baud
        rate than the bench's (a new servo at the factory's 57600)."""
        positions = positions or {}
        self.bench = Bench() if bench is None else bench
        self.servos = {i: EmulatedServo(i, model_number, position=positions.get(i, 0),
                                        return_delay_us=self.bench.return_delay_us,
                                        horn_limits=(horn_limits or {}).get(i),
                                        baudrate=(baudrates or {}).get(i, self.bench.baudrate))
                       for i in ids}
        for s in self.servos.values():
            s.table[ADDR_MODE] = operating_mode
        self.bus_silent = False
        self.corrupt_replies = False
        self.packets = 0
        self.crc_errors = 0
        self.stale: bytes | None = None   # parameters of a late reply sent before the next
        self.garbled = 0               # replies the noisy line garbled, and lost
        self.lost = 0
        self.drop_next_replies = 0     # the next this many replies are lost on the line
        self._rng = random.Random(self.bench.seed)
        self._outbox: list = []        # (delivery time, order, bytes): replies on their way
        self._order = 0
        self._bus_free_s = 0.0         # the half-duplex bus carries the last reply until then
        self._lock = threading.Lock()
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.port = os.ttyname(self._slave)
        self._halt = threading.Event()
        self._thread = threading.Thread(target=self._run, name="dxl-emulator", daemon=True)
        self._t0 = time.monotonic()

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        self._halt.set()
        self._thread.join(2.0)
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def servo(self, servo_id: int) -> EmulatedServo:
        return self.servos[servo_id]

    def present(self, servo_id: int) -> int:
        with self._lock:
            return self.servos[servo_id].get(ADDR_PRESENT, 4, signed=True)

    def all_goals(self) -> dict[int, list]:
        with self._lock:
            return {i: list(s.goals) for i, s in self.servos.items()}

    def horn(self, servo_id: int) -> float:
        """The horn's true multi-turn angle (ticks), whatever the servo reports."""
        with self._lock:
            return self.servos[servo_id].horn

    def horns(self, ids) -> list[float]:
        """horn() of each of ids, at one instant."""
        with self._lock:
            return [self.servos[int(i)].horn for i in ids]

    @property
    def violations(self) -> dict[int, list]:
        """Goals that would have taken a horn beyond its physical stops, per servo."""
        with self._lock:
            return {i: list(s.violations) for i, s in self.servos.items() if s.violations}

    def power_cycle(self, ids=None) -> None:
        """Cut the servos' power and restore it (all of them by default)."""
        with self._lock:
            for i in self.servos if ids is None else ids:
                self.servos[i].power_cycle()

    def cut_power(self, ids=None) -> None:
        """The servos lose power and stay without it: silent, torque off (the horns stop where
        they are) until restore_power."""
        with self._lock:
            for i in self.servos if ids is None else ids:
                self.servos[i].silent = True
                self.servos[i].table[ADDR_TORQUE] = 0

    def restore_power(self, ids=None) -> None:
        """Power back after cut_power: RAM reset, turn count lost, the servos answer again."""
        with self._lock:
            for i in self.servos if ids is None else ids:
                self.servos[i].power_cycle()
                self.servos[i].silent = False

    def now(self) -> float:
        return time.monotonic()

    # ------------------------------------------------------------------ the bus

    def _run(self) -> None:
        buf = bytearray()
        last = time.monotonic()
        while not self._halt.is_set():
            wait = 0.002
            if self._outbox:
                wait = min(wait, max(0.0, self._outbox[0][0] - time.monotonic()))
            ready, _, _ = select.select([self._master], [], [], wait)
            self._deliver(time.monotonic())
            now = time.monotonic()
            with self._lock:
                for s in self.servos.values():
                    s.advance(now - last, now)
            last = now
            if not ready:
                continue
            try:
                chunk = os.read(self._master, 4096)
            except OSError:
                time.sleep(0.01)   # the driver closed its side: wait for it to reopen
                continue
            buf.extend(chunk)
            while True:
                pkt = self._take_packet(buf)
                if pkt is None:
                    break
                self._handle(*pkt)

    def _take_packet(self, buf: bytearray):
        start = buf.find(HEADER)
        if start < 0:
            del buf[:-3]
            return None
        del buf[:start]
        if len(buf) < 7:
            return None
        length = int.from_bytes(buf[5:7], "little")
        if len(buf) < 7 + length:
            return None
        raw = bytes(buf[:7 + length])
        del buf[:7 + length]
        servo = raw[4]
        ok = crc16(raw[:-2]) == int.from_bytes(raw[-2:], "little")
        body = unstuff(raw[7:-2])
        return servo, body[0], body[1:], ok, len(raw)

    def _line_baud(self) -> int | None:
        """The baud rate the host's port is set to (the pty's termios), as the servos hear
        it; None when it is none of the standard ones (4.5 Mbps has no termios constant)."""
        try:
            speed = termios.tcgetattr(self._master)[5]
        except termios.error:
            return None
        return _TERMIOS_BAUD.get(speed)

    def _deliver(self, now: float) -> None:
        while self._outbox and self._outbox[0][0] <= now:
            _, _, data = heapq.heappop(self._outbox)
            try:
                os.write(self._master, data)
            except OSError:
                pass

    def _reply(self, servo: EmulatedServo, error: int, params: bytes = b"") -> None:
        """Queue a status packet: on the wire after the request and the replies before it,
        the servo's return delay and its own bytes; with the host at the adapter's next
        latency boundary."""
        if self.bus_silent or servo.silent:
            return
        data = packet(servo.servo_id, STATUS, bytes([error | servo.error_byte]) + params)
        if self.stale is not None:
            # A reply to an earlier request, late: it reaches the host first.
            data, self.stale = packet(servo.servo_id, STATUS, bytes([0]) + self.stale) + data, None
        if self.corrupt_replies:
            data = data[:-1] + bytes([data[-1] ^ 0xFF])
        bench = self.bench
        start = self._bus_free_s + servo.table[ADDR_RETURN_DELAY] * 2e-6
        self._bus_free_s = start + bench.wire_s(len(data))
        if self.drop_next_replies > 0:        # a burst of noise, for a test to aim
            self.drop_next_replies -= 1
            self.lost += 1
            return
        if bench.loss_rate and self._rng.random() < bench.loss_rate:
            self.lost += 1
            return
        if bench.garble_rate:
            raw = bytearray(data)
            for k in range(len(raw)):
                if self._rng.random() < bench.garble_rate:
                    raw[k] ^= 1 << self._rng.randrange(8)
                    self.garbled += 1
            data = bytes(raw)
        due = bench.delivered_at(self._bus_free_s)
        if due <= time.monotonic():
            # Already due: written now, not at the next turn of the loop, so that the emulator's
            # own scheduling (a thread sharing the GIL with the app) adds as little as it can.
            self._deliver(time.monotonic())
            os.write(self._master, data)
            return
        self._order += 1
        heapq.heappush(self._outbox, (due, self._order, data))

    def _handle(self, servo_id: int, instruction: int, params: bytes, crc_ok: bool,
                size: int = 0) -> None:
        self.packets += 1
        now = time.monotonic()
        with self._lock:
            # The request itself took its wire time; the replies follow it on the bus.
            self._bus_free_s = max(self._bus_free_s, now) + self.bench.wire_s(size)
            if self.bus_silent:
                return
            line = self._line_baud()
            targets = (sorted(self.servos.values(), key=lambda t: t.servo_id)
                       if servo_id == BROADCAST
                       else [self.servos[servo_id]] if servo_id in self.servos else [])
            targets = [t for t in targets if t.hears(now, line)]
            for s in targets:
                if not s.silent:
                    s._last_rx_s = now
            if not crc_ok:
                self.crc_errors += 1
                for s in targets if servo_id != BROADCAST else []:
                    self._reply(s, ERR_CRC)
                return
            if instruction == SYNC_WRITE:
                address = int.from_bytes(params[0:2], "little")
                size = int.from_bytes(params[2:4], "little")
                rest = params[4:]
                for k in range(0, len(rest), size + 1):
                    s = self.servos.get(rest[k])
                    if s is not None and not s.silent and s.hears(now, line):
                        s.write(address, rest[k + 1:k + 1 + size], now)
                return
            if instruction == SYNC_READ:
                address = int.from_bytes(params[0:2], "little")
                size = int.from_bytes(params[2:4], "little")
                for i in params[4:]:
                    s = self.servos.get(i)
                    if s is None or s.silent or not s.hears(now, line):
                        return   # the servos after a silent one wait for it: nothing more comes
                    self._reply(s, 0, bytes(s.table[address:address + size]))
                return
            if servo_id == BROADCAST and instruction == PING:
                for s in targets:            # each in turn, in the order of their ids
                    if not s.silent:
                        self._reply(s, 0, s.model_number.to_bytes(2, "little")
                                    + bytes([s.firmware]))
                return
            if servo_id == BROADCAST or not targets:
                return
            s = targets[0]
            if instruction == PING:
                self._reply(s, 0, s.model_number.to_bytes(2, "little") + bytes([s.firmware]))
            elif instruction == READ:
                address = int.from_bytes(params[0:2], "little")
                size = int.from_bytes(params[2:4], "little")
                self._reply(s, 0, bytes(s.table[address:address + size]))
            elif instruction == WRITE:
                address = int.from_bytes(params[0:2], "little")
                error = s.write(address, params[2:], now)
                self._reply(s, error)            # from the id it had: then it takes the new one
                new_id = s.table[ADDR_ID]
                if new_id != s.servo_id:
                    del self.servos[s.servo_id]
                    s.servo_id = new_id
                    self.servos[new_id] = s
            elif instruction == REBOOT:
                # The status first, then the restart (the e-Manual): RAM and turns lost.
                self._reply(s, 0)
                s.reboot(now)
            else:
                self._reply(s, ERR_INSTRUCTION)
