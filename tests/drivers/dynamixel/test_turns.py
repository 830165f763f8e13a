"""Turns that survive power, a bus that tolerates what buses do, a watchdog armed last: the
Dynamixel actuator through dynamixel-sdk against an emulator that loses its turn count at
power-off and on a mode write, as the e-Manual says the servos do."""

import time

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from drivers.dynamixel.actuator import DynamixelTendonActuator
from drivers.dynamixel.bus import DynamixelBus
from drivers.dynamixel.emulator import Bench, DynamixelEmulator
from drivers.dynamixel.spool import SpoolCalibration
from drivers.dynamixel.turns import load_turns, turns_contradicted, unwrap
from drivers.interfaces import DeviceError
from tests.drivers.dynamixel.conftest import FLAT, IDS, settings

# Spools whose zero (80 mm, the shortest) lies two turns up: the robot's whole travel spans
# two more turns, as on a real bench.
ZERO = 2 * 4096 + 300
CAL = SpoolCalibration(0.08, np.full((2, 3), ZERO), 0.01, np.ones((2, 3)))
TICKS_PER_M = 4096 / (2 * np.pi * 0.01)


def horn_stops():
    """The physical stops in true horn ticks: the length stops, 2 mm beyond."""
    lo, hi = ZERO + (0.08 - 0.202) * TICKS_PER_M, ZERO + (0.08 - 0.078) * TICKS_PER_M
    return {i: (lo, hi) for i in FLAT}


def bench_at(length_m, **kw):
    tick = int(round(ZERO + (0.08 - length_m) * TICKS_PER_M))
    return DynamixelEmulator(FLAT, positions=dict.fromkeys(FLAT, tick), operating_mode=4,
                             horn_limits=horn_stops(), **kw)


def actuator(emu, tmp_path, baud=1_000_000, **kw):
    return DynamixelTendonActuator(DynamixelBus(emu.port, baud, latency_timer_ms=1.0),
                                   settings(calibration=CAL, turns_path=tmp_path / "t.json",
                                            **kw))


def true_lengths(emu):
    return np.array([[0.08 - (emu.horn(i) - ZERO) / TICKS_PER_M for i in row] for row in IDS])


@given(st.integers(-10**6, 10**6), st.integers(-1000, 1000), st.integers(-5, 5))
def test_unwrap_finds_the_turn_a_reading_lost(saved, drift, turns):
    reading = saved + drift - turns * 4096
    found = unwrap(reading, saved)
    assert found.position == saved + drift and found.turns_added == turns
    assert found.drift_ticks == abs(drift)


@given(st.lists(st.floats(0.08, 0.20), min_size=6, max_size=6),
       st.lists(st.floats(-0.006, 0.006), min_size=6, max_size=6),
       st.integers(0, 5), st.sampled_from([-1, 1]), st.sampled_from([0.01, 0.0125]))
def test_the_camera_check_names_exactly_the_tendon_a_whole_turn_off(lengths, fit_error, wrong,
                                                                  sign, spool_radius_m):
    """Against an independent account: the camera's estimate within a fit's error (6 mm) of
    the truth; the driver's lengths true but for one tendon a whole spool turn off."""
    ids = np.array(IDS)
    truth = np.reshape(lengths, (2, 3))
    camera = truth + np.reshape(fit_error, (2, 3))
    names = {int(i): f"servo {i}" for i in ids.ravel()}
    assert turns_contradicted(truth, camera, ids, spool_radius_m, names.get) is None
    driver = truth.copy()
    driver.flat[wrong] += sign * 2 * np.pi * spool_radius_m
    found = turns_contradicted(driver, camera, ids, spool_radius_m, names.get)
    named = [i for i in names if f"servo {i} reads" in found]
    assert named == [int(ids.flat[wrong])] and "calibrate tendons" in found
    # Nothing to compare against (a section unseen leaves NaN): no verdict, not a refusal.
    camera[1] = np.nan
    assert turns_contradicted(driver, camera, ids, spool_radius_m, names.get) is None


def test_after_a_power_cut_the_lengths_are_the_true_ones_and_no_goal_passes_a_stop(tmp_path):
    with bench_at(0.10) as emu:
        act = actuator(emu, tmp_path)
        act.connect()
        act.command(np.full((2, 3), 0.11))
        for _ in range(40):
            act.poll()
        act.close()
        assert load_turns(tmp_path / "t.json")          # saved at exit
        before = emu.present(1)
        emu.power_cycle()
        assert emu.present(1) == before - 4096           # the servo lost a turn
        act = actuator(emu, tmp_path)
        act.connect()
        np.testing.assert_allclose(act.measured(), true_lengths(emu), atol=1e-3)
        assert all(v.startswith("resolved") for v in act.turns.values())
        for target in (0.08, 0.2, 0.08):                 # the stops, both ways
            for _ in range(60):
                act.command(np.full((2, 3), target))
        np.testing.assert_allclose(act.measured(), true_lengths(emu), atol=1e-3)
        act.close()
        assert emu.violations == {}


def test_a_spool_turned_while_unpowered_is_refused_by_name(tmp_path):
    with bench_at(0.15) as emu:
        act = actuator(emu, tmp_path)
        act.connect()
        act.close()
        emu.servo(5)._fpos += 2048                       # half a turn by hand, unpowered
        emu.power_cycle()
        with pytest.raises(DeviceError, match=r"servo 5 \(section 2, tendon 2\).*turn is "
                                              r"unknown.*calibrate tendons"):
            actuator(emu, tmp_path).connect()


def test_connect_keeps_the_turn_count_of_servos_already_in_extended_mode(tmp_path):
    with bench_at(0.12) as emu:
        before = emu.present(1)
        act = actuator(emu, tmp_path)
        act.connect()
        assert emu.present(1) == before                  # no operating-mode write
        np.testing.assert_allclose(act.measured(), 0.12, atol=1e-3)
        act.close()


def test_a_power_cut_while_running_is_a_fault_naming_the_servo(tmp_path):
    with bench_at(0.10) as emu:
        act = actuator(emu, tmp_path)
        act.connect()
        act.command(np.full((2, 3), 0.10))
        emu.power_cycle([3])
        with pytest.raises(DeviceError, match=r"servo 3 .*jumped"):
            act.command(np.full((2, 3), 0.10))
        assert emu.violations == {}
        act.close()


def test_missed_replies_are_counted_and_three_in_a_row_fault_naming_the_servo(tmp_path):
    with bench_at(0.15) as emu:
        act = actuator(emu, tmp_path)
        act.connect()
        emu.servo(4).silent = True
        for _ in range(2):
            act.command(np.full((2, 3), 0.15))          # held: counted, not a fault
        assert act.missed_replies == 2 and act.health()["replies missed"] == 2
        with pytest.raises(DeviceError, match=r"servo 4.*3 cycles in a row"):
            act.command(np.full((2, 3), 0.15))
        emu.servo(4).silent = False
        act.close()


def test_on_a_slow_bench_connect_arms_the_watchdog_last(tmp_path):
    """57600 baud and a 16 ms latency timer: about 110 ms a servo to set up. A watchdog armed
    per servo would expire on the first while the last is set up."""
    slow = Bench(baudrate=57600, latency_timer_ms=16.0)
    with bench_at(0.15, bench=slow) as emu:
        act = DynamixelTendonActuator(DynamixelBus(emu.port, 57600, latency_timer_ms=16.0),
                                      settings(calibration=CAL, turns_path=tmp_path / "t.json",
                                               watchdog_s=0.3))
        act.connect()
        for _ in range(3):
            act.command(np.full((2, 3), 0.15))             # no "bus watchdog expired"
        act.close()


def test_the_reply_timeout_counts_the_wire_the_return_delays_and_the_latency_timer(emulator):
    unknown = DynamixelBus(emulator.port, 57600)
    assert unknown.latency_timer_ms == 16.0 and not unknown.latency_timer_known
    assert "latency_timer_ms" in unknown.latency_warning()
    bus = DynamixelBus(emulator.port, 57600, latency_timer_ms=16.0)
    # Six servos' positions at 57600 baud: 20 bytes out, 6 x 15 back, 6 x 0.5 ms, 16 ms.
    expected = ((20 + 90) * 10 / 57600 + 6 * 500e-6 + 0.016) * 1.1 + 0.010
    assert bus.reply_timeout_s(20, [15] * 6) == pytest.approx(expected)
    assert expected > 0.0356                         # the old budget: reply bytes + 20 ms
    fast = DynamixelBus(emulator.port, 1_000_000, latency_timer_ms=1.0)
    assert fast.latency_warning() is None and fast.reply_timeout_s(20, [15] * 6) < 0.02


@pytest.mark.parametrize("damage", ["{not json", '{"positions": [1, 2]}', ""])
def test_a_damaged_turns_file_refuses_connect_naming_the_file_and_the_fix(tmp_path, damage):
    with bench_at(0.12) as emu:
        (tmp_path / "t.json").write_text(damage)
        act = actuator(emu, tmp_path)
        with pytest.raises(DeviceError, match=r"turns file .*t\.json is damaged.*calibrate "
                                              r"tendons"):
            act.connect()
        # Nothing was moved or enabled on the way: the servos are as they were.
        assert all(emu.servo(i).table[64] == 0 for i in FLAT)          # Torque Enable


def test_the_periodic_writer_and_write_now_never_race_and_the_newest_positions_win(tmp_path,
                                                                                 monkeypatch):
    """A slow disk (an fsync of 5 ms; hundreds while a browser writes its cache): the writer's
    thread is inside its write when write_now comes (both use the same temporary file)."""
    import os
    import time

    from drivers.dynamixel import turns
    from drivers.dynamixel.turns import TurnsWriter

    real_fsync = os.fsync
    monkeypatch.setattr(turns.os, "fsync", lambda fd: (time.sleep(0.005), real_fsync(fd)))
    writer, path = TurnsWriter(tmp_path / "t.json"), tmp_path / "t.json"
    errors = []
    for k in range(40):
        writer.submit({1: k})                   # the thread starts writing it ...
        time.sleep(0.002)
        try:
            writer.write_now({1: 10_000 + k})    # ... and the caller writes a newer one
        except DeviceError as exc:
            errors.append(str(exc))
        assert writer.error is None, writer.error
        time.sleep(0.008)                        # the thread's write has ended by now
        assert load_turns(path) == {1: 10_000 + k}   # the older set never lands over it
    writer.close()
    assert errors == []


def test_an_overload_faults_naming_the_servo_and_recover_brings_it_back_with_its_turn(tmp_path):
    """A tendon servo overloads mid-run (the e-Manual: torque off, latched until a reboot): the
    fault names it, the error and its tendon's lengths; Recover reboots it (its turn count
    lost, as at power-on) and restores the turn from the saved positions."""
    with bench_at(0.10) as emu:
        act = actuator(emu, tmp_path)
        act.connect()
        for _ in range(25):                               # 20 mm/s: there in 0.5 s
            act.command(np.full((2, 3), 0.11))
            time.sleep(0.04)
        emu.servo(4).inject_hardware_error(0x20)          # overload
        with pytest.raises(DeviceError, match=r"servo 4 \(section 2, tendon 1\): hardware error: "
                                              r"overload \(latched.*commanded 110\.0 mm and "
                                              r"measured 110\.\d mm.*devices reboot 4"):
            for _ in range(5):
                act.command(np.full((2, 3), 0.11))
        with pytest.raises(DeviceError, match="Stop first"):
            act.recover()
        act.stop()
        said = act.recover()
        assert "servo 4 (section 2, tendon 1) rebooted (overload" in said, said
        assert emu.servo(4).table[70] == 0 and emu.servo(4).table[64] == 1   # cleared, torque on
        np.testing.assert_allclose(act.measured(), true_lengths(emu), atol=1e-3)
        assert act.command(np.full((2, 3), 0.12)).held          # the latch stays until Start
        act.resume()
        for _ in range(25):
            act.command(np.full((2, 3), 0.12))
            time.sleep(0.04)
        np.testing.assert_allclose(act.measured(), 0.12, atol=1e-3)
        np.testing.assert_allclose(act.measured(), true_lengths(emu), atol=1e-3)
        assert "nothing to recover" in (act.stop(), act.recover())[1]
        act.close()
        assert emu.violations == {}


@pytest.mark.parametrize("period_s, retried", [(None, True), (0.05, False)])
def test_on_a_slow_bus_a_failed_read_is_retried_only_within_the_cycle(tmp_path, period_s,
                                                                       retried):
    """57600 baud behind a 16 ms latency timer: one sync read of six servos may take 52 ms.
    Within a 50 ms period there is no time for its retry after a failure: the cycle holds and
    counts a missed reply instead of running into the next periods (the watchdog's three)."""
    slow = Bench(baudrate=57600, latency_timer_ms=16.0)
    with bench_at(0.15, bench=slow) as emu:
        act = DynamixelTendonActuator(DynamixelBus(emu.port, 57600, latency_timer_ms=16.0),
                                      settings(calibration=CAL, turns_path=tmp_path / "t.json",
                                               period_s=period_s, error_poll_s=60.0))
        act.connect()
        act.command(np.full((2, 3), 0.15))
        errors, missed = act.bus.errors, act.missed_replies
        emu.drop_next_replies = 6                     # the first try's replies, all six
        act.command(np.full((2, 3), 0.15))
        assert act.bus.errors == errors + 1           # one failed transfer either way
        assert act.missed_replies == missed + (0 if retried else 1)
        np.testing.assert_allclose(act.measured(), 0.15, atol=1e-3)
        act.close()


def test_the_latency_warning_names_the_shipped_udev_rule_which_sets_1_ms():
    from pathlib import Path

    from drivers.dynamixel.bus_timing import UDEV_INSTALL

    rule = Path(__file__).resolve().parents[3] / "static/udev/99-dynamixel-latency.rules"
    assert rule.name in UDEV_INSTALL and 'ATTR{latency_timer}="1"' in rule.read_text()
    bus = DynamixelBus("/dev/ttyUSB0", 57600, latency_timer_ms=16.0)
    bus.latency_timer_known = True                      # as read from sysfs
    assert UDEV_INSTALL in bus.latency_warning()
