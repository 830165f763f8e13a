"""The emulator is as unkind as the e-Manual says a servo is: checked on raw packets (no driver),
so that the driver's tests stand on a device that behaves like hardware."""

import os
import select
import termios
import time

import pytest

from drivers.dynamixel.emulator import (
    ADDR_GOAL,
    ADDR_MODE,
    ADDR_PRESENT,
    ADDR_TORQUE,
    PING,
    READ,
    WRITE,
    Bench,
    DynamixelEmulator,
    packet,
)


def transfer(emu, servo, instruction, params=b"", expect=True, timeout_s=0.5):
    """Send one packet on the host side of the pty; (the reply bytes, seconds to the reply)."""
    fd = os.open(emu.port, os.O_RDWR | os.O_NOCTTY)
    try:
        # The line at the bench's baud rate: the servos hear nothing at another.
        attrs = termios.tcgetattr(fd)
        attrs[4] = attrs[5] = getattr(termios, f"B{emu.bench.baudrate}")
        termios.tcsetattr(fd, termios.TCSANOW, attrs)
        t0 = time.monotonic()
        os.write(fd, packet(servo, instruction, params))
        if not expect:
            time.sleep(0.01)
            return b"", 0.0
        ready, _, _ = select.select([fd], [], [], timeout_s)
        if not ready:
            return b"", None
        elapsed = time.monotonic() - t0
        time.sleep(0.005)
        return os.read(fd, 4096), elapsed
    finally:
        os.close(fd)


def write(emu, servo, address, value, size):
    return transfer(emu, servo, WRITE, address.to_bytes(2, "little")
                    + int(value & ((1 << 8 * size) - 1)).to_bytes(size, "little"))


def read_present(emu, servo):
    reply, _ = transfer(emu, servo, READ, ADDR_PRESENT.to_bytes(2, "little")
                        + (4).to_bytes(2, "little"))
    return int.from_bytes(reply[9:13], "little", signed=True)


def test_power_loses_the_turn_count_and_keeps_the_absolute_angle():
    with DynamixelEmulator([1], positions={1: 3 * 4096 + 1000}) as emu:
        assert read_present(emu, 1) == 3 * 4096 + 1000
        emu.power_cycle()
        assert read_present(emu, 1) == 1000
        assert emu.horn(1) == pytest.approx(3 * 4096 + 1000)      # the horn did not move
        assert emu.servo(1).table[ADDR_TORQUE] == 0


def test_an_operating_mode_change_loses_the_turn_count_too():
    with DynamixelEmulator([1], positions={1: -2 * 4096 + 100}) as emu:
        write(emu, 1, ADDR_MODE, 4, 1)
        assert read_present(emu, 1) == 100
        write(emu, 1, ADDR_MODE, 4, 1)                  # the same mode again: nothing changes
        assert read_present(emu, 1) == 100


def test_a_goal_beyond_the_physical_stops_is_recorded_from_the_true_horn_angle():
    with DynamixelEmulator([1], positions={1: 4096 + 500},
                           horn_limits={1: (0, 3 * 4096)}) as emu:
        emu.power_cycle()                                # present 500, horn 4596
        write(emu, 1, ADDR_GOAL, 3 * 4096, 4)            # torque off: it drives nothing
        assert emu.violations == {}
        write(emu, 1, ADDR_TORQUE, 1, 1)                 # now the horn goes for 4 * 4096
        assert emu.violations and emu.violations[1][-1][2] == 4 * 4096


def test_replies_take_their_wire_time_and_the_adapters_latency_timer():
    slow = Bench(baudrate=57600, latency_timer_ms=16.0, return_delay_us=500)
    with DynamixelEmulator([1], positions={1: 0}, bench=slow) as emu:
        times = [transfer(emu, 1, PING)[1] for _ in range(5)]
    # 10 bytes out and 14 back at 57600 baud, 0.5 ms: 4.7 ms on the wire, then up to 16 ms.
    assert min(times) >= 0.0045 and max(times) <= 0.040
    with DynamixelEmulator([1], positions={1: 0}) as emu:            # 1 Mbps, 1 ms
        fast = [transfer(emu, 1, PING)[1] for _ in range(5)]
    assert sorted(fast)[2] < sorted(times)[2]


def test_a_noisy_line_garbles_and_loses_replies_at_its_rates():
    noisy = Bench(garble_rate=0.02, loss_rate=0.2, seed=1)
    with DynamixelEmulator([1], positions={1: 0}, bench=noisy) as emu:
        replies = [transfer(emu, 1, PING, timeout_s=0.05)[0] for _ in range(60)]
    assert emu.lost >= 4 and emu.garbled >= 3
    assert sum(not r for r in replies) == emu.lost
