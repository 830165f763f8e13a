"""The Dynamixel tendon actuator and gripper through dynamixel-sdk and pyserial, against the
Protocol 2.0 emulator on a pty (drivers/dynamixel/emulator)."""

import os
import time

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from drivers.dynamixel.actuator import (
    DynamixelTendonActuator,
    profile_velocity_for,
)
from drivers.dynamixel.bus import DynamixelBus
from drivers.dynamixel.emulator import (
    ADDR_MODE,
    ADDR_PROFILE_VELOCITY,
    ADDR_TORQUE,
    ADDR_WATCHDOG,
    DynamixelEmulator,
    crc16,
    packet,
    unstuff,
)
from drivers.dynamixel.gripper import DynamixelGripper
from drivers.dynamixel.spool import SpoolCalibration
from drivers.interfaces import DeviceError
from tests.drivers.dynamixel.conftest import CAL, FLAT, IDS, ZERO, settings


def expected_tick(length_m, direction):
    # The formula, written out independently of drivers.dynamixel.spool.
    return ZERO + direction * (0.08 - length_m) / 0.01 * 4096 / (2 * np.pi)


def test_emulator_crc_matches_the_sdk_table():
    from dynamixel_sdk import PacketHandler

    ph = PacketHandler(2.0)
    rng = np.random.default_rng(0)
    for _ in range(200):
        data = os.urandom(int(rng.integers(1, 40)))
        assert crc16(data) == ph.updateCRC(0, list(data), len(data))
    body = bytes([0x03, 0xFF, 0xFF, 0xFD, 0x01])
    raw = packet(1, 0x55, body[1:])
    assert unstuff(raw[7:-2]) == bytes([0x55]) + body[1:]   # stuffed on the wire, not in data


@given(st.lists(st.floats(0.08, 0.20), min_size=6, max_size=6))
def test_calibration_round_trip(lengths):
    lengths = np.array(lengths).reshape(2, 3)
    ticks = CAL.ticks(lengths)
    np.testing.assert_allclose(ticks, np.rint(expected_tick(lengths, CAL.directions)))
    np.testing.assert_allclose(CAL.lengths(ticks), lengths, atol=CAL.tolerance_m())


def test_connect_sets_mode_watchdog_velocity_and_torque(emulator, actuator):
    for i in FLAT:
        s = emulator.servo(i)
        assert s.get(ADDR_MODE, 1) == 4 and s.get(ADDR_TORQUE, 1) == 1
        assert s.get(ADDR_WATCHDOG, 1) == 25                       # 0.5 s in 20 ms units
        assert s.get(ADDR_PROFILE_VELOCITY, 4) == profile_velocity_for(0.02, 0.01)
    assert actuator.models == {i: 1020 for i in FLAT}
    np.testing.assert_allclose(actuator.accepted(), 0.08)
    # The profile velocity is the tendon speed limit: 0.02 m/s on a 10 mm spool is 19.1 rpm.
    assert profile_velocity_for(0.02, 0.01) * 0.229 <= 19.1 < (profile_velocity_for(0.02, 0.01)
                                                              + 1) * 0.229


def test_command_writes_the_goal_ticks_and_reads_back(emulator, actuator):
    target = np.array([[0.085, 0.082, 0.081], [0.083, 0.084, 0.0805]])
    report = actuator.command(target)
    assert not report.clipped and not report.rejected
    goals = emulator.all_goals()
    for (k, j), servo in np.ndenumerate(np.array(IDS)):
        assert goals[servo][-1][1] == round(expected_tick(target[k, j], CAL.directions[k, j]))
    for _ in range(6):   # at the profile velocity a 5 mm step takes 0.26 s; poll as the loop does
        time.sleep(0.1)
        measured = actuator.poll().measured_m
    np.testing.assert_allclose(measured, target, atol=2 * CAL.tolerance_m())


def test_goals_never_leave_the_stops(emulator, actuator):
    report = actuator.command(np.full((2, 3), 0.5))
    assert report.clipped
    np.testing.assert_allclose(report.accepted_m, 0.20)
    report = actuator.command(np.full((2, 3), -1.0))
    np.testing.assert_allclose(report.accepted_m, 0.08)
    lo, hi = sorted([expected_tick(0.08, 1), expected_tick(0.20, 1)])
    for servo, goals in emulator.all_goals().items():
        if servo == 7:
            continue
        direction = CAL.directions.ravel()[FLAT.index(servo)]
        lo, hi = sorted([expected_tick(0.08, direction), expected_tick(0.20, direction)])
        assert all(lo - 1 <= g <= hi + 1 for _, g in goals)


def test_unusable_command_is_refused_without_a_write(emulator, actuator):
    before = emulator.all_goals()
    bad = np.full((2, 3), 0.1)
    bad[1, 2] = np.nan
    assert actuator.command(bad).rejected
    assert actuator.command(np.full((3, 3), 0.1)).rejected
    assert emulator.all_goals() == before


def test_missing_servo_refuses_to_start_naming_it():
    with DynamixelEmulator([1, 2, 3, 4, 6], positions=dict.fromkeys([1, 2, 3, 4, 6], ZERO)) as emu:
        act = DynamixelTendonActuator(DynamixelBus(emu.port, 1_000_000), settings())
        with pytest.raises(DeviceError, match=r"servo 5 \(section 2, tendon 2\) does not answer"):
            act.connect()
        act.close()


def test_servo_outside_the_stops_refuses_to_start():
    positions = dict.fromkeys(FLAT, ZERO)
    positions[2] = ZERO - 10000            # tendon 2 would be 0.25 m long
    with DynamixelEmulator(FLAT, positions=positions, operating_mode=4) as emu:
        act = DynamixelTendonActuator(DynamixelBus(emu.port, 1_000_000), settings())
        with pytest.raises(DeviceError, match=r"servo 2 .* outside the stops"):
            act.connect()
        act.close()


def test_hardware_error_is_a_fault_naming_the_servo_and_hold_stops_the_others(emulator,
                                                                            actuator):
    actuator.command(np.full((2, 3), 0.1))
    time.sleep(0.3)
    emulator.servo(5).inject_hardware_error(0x20)
    with pytest.raises(DeviceError, match=r"servo 5 \(section 2, tendon 2\): hardware error: "
                                          "overload"):
        actuator.command(np.full((2, 3), 0.1))
    report = actuator.hold()
    assert report.reason == "hold"
    time.sleep(0.1)
    for i in FLAT:
        s = emulator.servo(i)
        assert s.goals[-1][1] == pytest.approx(emulator.present(i), abs=120)


def test_silent_bus_is_a_fault_after_the_missed_replies_limit(emulator, actuator):
    emulator.bus_silent = True
    t0 = time.monotonic()
    for _ in range(2):                                   # counted cycles: not yet a fault
        actuator.command(np.full((2, 3), 0.09))
    with pytest.raises(DeviceError, match="no reply.*3 cycles in a row"):
        actuator.command(np.full((2, 3), 0.09))
    assert time.monotonic() - t0 < 1.5                   # three cycles, each within its retry
    assert actuator.bus.errors >= 6                      # each tried, and tried once more
    # The goals go to the last measured positions, but nothing confirms where the tendons are.
    with pytest.raises(DeviceError, match="hold not confirmed"):
        actuator.hold()


def test_corrupt_replies_are_a_fault_after_the_missed_replies_limit(emulator, actuator):
    emulator.corrupt_replies = True
    actuator.poll()
    actuator.poll()
    with pytest.raises(DeviceError, match="does not parse"):
        actuator.poll()


def test_watchdog_expiry_is_reported_and_cleared_by_a_reconnect(emulator, actuator):
    time.sleep(0.8)                                      # the host is silent > 0.5 s
    with pytest.raises(DeviceError, match="watchdog expired"):
        for _ in range(2):          # the error status one poll, the watchdogs the next
            actuator.poll()
    actuator.close()
    actuator.connect()
    actuator.poll()


def test_a_tripped_watchdog_is_named_and_the_next_start_clears_it(emulator, actuator):
    actuator.command(np.full((2, 3), 0.10))
    time.sleep(0.8)                                      # a freeze of the whole program
    with pytest.raises(DeviceError, match=r"servo 1 \(section 1, tendon 1\).*servo 6 .*"
                                          r"watchdog expired.*Start clears it"):
        for _ in range(2):          # the error status one poll, the watchdogs the next
            actuator.poll()
    actuator.stop()                                      # the loop's fault holds and latches
    actuator.resume()                                    # ... and the operator's Start
    assert actuator.tripped and actuator.tripped[-1][1] == FLAT
    stopped_at = actuator.measured().copy()
    end = time.monotonic() + 0.5
    while time.monotonic() < end:                        # commands and moves again
        actuator.command(np.full((2, 3), 0.12))
    assert np.all(actuator.measured() > stopped_at + 0.005)


def test_close_holds_with_torque_on_and_release_turns_it_off(emulator, actuator):
    actuator.command(np.full((2, 3), 0.09))
    actuator.close()
    assert all(emulator.servo(i).get(ADDR_TORQUE, 1) == 1 for i in FLAT)
    actuator.release()
    assert all(emulator.servo(i).get(ADDR_TORQUE, 1) == 0 for i in FLAT)


def test_gripper_on_the_same_bus_does_not_block(emulator, actuator):
    gripper = DynamixelGripper(actuator.bus, 7, open_position=2048, closed_position=1024)
    gripper.connect()
    t0 = time.monotonic()
    report = gripper.command(True)
    # Returns before the jaws move (closing takes about 0.3 s here).
    assert time.monotonic() - t0 < 0.2 and report.closed and gripper.closed
    assert emulator.servo(7).goals[-1][1] == 1024
    time.sleep(0.5)
    gripper.refresh()                                # the control thread's, between cycles
    packets = emulator.packets
    health = gripper.health()
    assert emulator.packets == packets               # health itself does no bus I/O
    assert health["gripper"] == "closed" and abs(health["gripper position"] - 1024) < 50
    emulator.servo(7).inject_hardware_error(0x04)
    gripper.refresh()
    assert "overheating" in gripper.health()["gripper error"]


def test_missing_gripper_is_named():
    with DynamixelEmulator(FLAT, positions=dict.fromkeys(FLAT, ZERO)) as emu:
        bus = DynamixelBus(emu.port, 1_000_000)
        with pytest.raises(DeviceError, match="gripper servo 7 does not answer"):
            DynamixelGripper(bus, 7, 2048, 1024).connect()
        bus.close()


def test_missing_port_is_a_clear_error():
    act = DynamixelTendonActuator(DynamixelBus("/dev/does-not-exist", 57600), settings())
    with pytest.raises(DeviceError, match="cannot open the servo bus /dev/does-not-exist"):
        act.connect()


def test_a_late_reply_to_another_request_is_not_read_as_this_ones(emulator, actuator):
    """A status that came after its request's timeout (here a 4-byte position) and reaches the
    host just before the answer to a 1-byte read must not pass for that answer."""
    from drivers.dynamixel.bus import HARDWARE_ERROR_STATUS

    emulator.stale = (4 + 2048).to_bytes(4, "little")      # its first byte would read as 4
    assert actuator.bus.read(1, HARDWARE_ERROR_STATUS) == 0  # refused, retried, read right
    assert actuator.bus.errors >= 1


# Routed from the base (two sections): a section-2 tendon runs through section 1 too, so its
# motor's stops are the sums of both sections' ranges, and its zero length is the sum too.
ROUTED_LOW = np.array([[0.08] * 3, [0.16] * 3])
ROUTED_HIGH = np.array([[0.20] * 3, [0.40] * 3])
ROUTED_CAL = SpoolCalibration(np.array([[0.08] * 3, [0.16] * 3]), np.full((2, 3), ZERO), 0.01,
                              np.ones((2, 3)))


def test_each_motors_own_stops_bound_its_goals_on_the_wire(emulator):
    act = DynamixelTendonActuator(DynamixelBus(emulator.port, 1_000_000), settings(
        calibration=ROUTED_CAL, length_min_m=ROUTED_LOW, length_max_m=ROUTED_HIGH))
    act.connect()
    try:
        np.testing.assert_allclose(act.accepted(), ROUTED_LOW)
        report = act.command(np.full((2, 3), 0.3))
        assert report.clipped
        np.testing.assert_allclose(report.accepted_m, [[0.20] * 3, [0.30] * 3])
        goals = {servo: g[-1][1] for servo, g in emulator.all_goals().items() if servo != 7}
        for k, row in enumerate(IDS):
            for servo, length in zip(row, report.accepted_m[k], strict=True):
                # The spool formula written out, each motor from its own zero length.
                turns = (ROUTED_CAL.length_at_zero_m[k, 0] - length) / 0.01
                assert abs(goals[servo] - (ZERO + turns * 4096 / (2 * np.pi))) <= 1
    finally:
        act.close()


def test_a_servo_outside_its_own_stops_refuses_to_start_naming_them():
    positions = dict.fromkeys(FLAT, ZERO)
    positions[5] = ZERO + 2000             # section 2's tendon 2 at 0.129 m, below its 0.16
    with DynamixelEmulator(FLAT, positions=positions, operating_mode=4) as emu:
        act = DynamixelTendonActuator(DynamixelBus(emu.port, 1_000_000), settings(
            calibration=ROUTED_CAL, length_min_m=ROUTED_LOW, length_max_m=ROUTED_HIGH))
        with pytest.raises(DeviceError, match=r"servo 5 .* outside the stops \[0.16, 0.4\] m"):
            act.connect()
        act.close()
