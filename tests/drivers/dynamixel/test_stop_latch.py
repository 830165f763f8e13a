"""A Stop cannot be overtaken: once the actuator's stop() has returned, no goal reaches a servo
until resume(), whatever phase of a command the Stop came in. Through dynamixel-sdk against the
emulated bus, whose log of goal writes is the judge."""

import threading
import time

import numpy as np
import pytest

from drivers.interfaces import DeviceError
from tests.drivers.dynamixel.conftest import transfer_stuck


def stop_at_random_phases(actuator, emulator, stops: int = 200, seed: int = 3):
    """Stop while a commander thread commands as fast as the bus allows, `stops` times at
    random phases of its transfers, and resume. Returns (goal writes the emulator took after a
    stop had returned, the commands sent, the commands refused as held)."""
    rng = np.random.default_rng(seed)
    halt = threading.Event()
    sent = {"n": 0, "held": 0}

    def commander():
        # As the control loop does, as fast as the bus allows: each command moves every tendon.
        k = 0
        while not halt.is_set():
            k += 1
            target = np.full(actuator.accepted().shape, 0.10 + 0.01 * (k % 5))
            report = actuator.command(target)
            sent["held" if report.held else "n"] += 1

    thread = threading.Thread(target=commander, daemon=True)
    thread.start()
    late_writes = 0
    try:
        for _ in range(stops):
            time.sleep(float(rng.uniform(0.0, 0.012)))      # a random phase of the transfers
            actuator.stop()
            # A read is answered after every packet before it: the hold's own goals are in.
            actuator.poll()
            after = {i: len(g) for i, g in emulator.all_goals().items()}
            time.sleep(0.004)                                # the commander keeps trying
            actuator.poll()
            now = {i: len(g) for i, g in emulator.all_goals().items()}
            late_writes += sum(now[i] - after[i] for i in after)
            actuator.resume()
    finally:
        halt.set()
        thread.join(2.0)
    return late_writes, sent["n"], sent["held"]


def test_a_stop_at_any_phase_of_the_commands_is_never_followed_by_a_goal_write(
        actuator, emulator):
    late_writes, sent, held = stop_at_random_phases(actuator, emulator)
    assert late_writes == 0
    assert held > 0 and sent > 200        # the commands did interleave the Stops


def test_commands_are_refused_while_stopped_and_accepted_after_resume(actuator):
    actuator.command(np.full((2, 3), 0.12))
    held = actuator.stop().accepted_m
    report = actuator.command(np.full((2, 3), 0.15))
    assert report.held and not report.rejected
    np.testing.assert_array_equal(actuator.accepted(), held)
    actuator.resume()
    assert not actuator.command(np.full((2, 3), 0.15)).held
    np.testing.assert_allclose(actuator.accepted(), 0.15)


def test_a_hold_whose_positions_cannot_be_read_is_not_confirmed(actuator, emulator):
    actuator.command(np.full((2, 3), 0.12))
    emulator.bus_silent = True
    with pytest.raises(DeviceError, match="hold not confirmed"):
        actuator.hold()


def test_stop_waits_for_a_stuck_transfer_no_longer_than_asked(actuator):
    with transfer_stuck(actuator):
        t0 = time.monotonic()
        with pytest.raises(DeviceError, match="busy"):
            actuator.stop(timeout_s=0.1)
        assert time.monotonic() - t0 < 0.5
    assert actuator.command(np.full((2, 3), 0.12)).held    # the latch took effect all the same


def test_a_hold_tolerates_a_missed_reply_as_a_command_does(actuator, emulator):
    actuator.command(np.full((2, 3), 0.12))
    before = actuator.missed_replies
    # Every reply of the bus's two tries of one read lost on the line (the bus tries a sync
    # read twice): a missed reply, as a command counts one.
    emulator.drop_next_replies = 6 + 1
    report = actuator.hold()                  # read again: confirmed
    assert report.reason.startswith("hold")
    assert actuator.missed_replies == before + 1
    # As many misses as the limit allows in a row are not confirmed.
    emulator.drop_next_replies = actuator.settings.missed_replies_limit * 2 * 6
    with pytest.raises(DeviceError, match="hold not confirmed"):
        actuator.hold()
    emulator.drop_next_replies = 0


def test_health_never_waits_for_the_bus(actuator):
    with transfer_stuck(actuator):                  # owns the bus for 5 s
        t0 = time.monotonic()
        health = actuator.health()
        assert time.monotonic() - t0 < 0.05
        assert health["bus errors"] == 0 and "replies missed" in health
