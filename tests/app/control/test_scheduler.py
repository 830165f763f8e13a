"""The one scheduler (app.control.thread.ControlThread) on the simulated clock, as every headless
run uses it: the schedule, the world's step outside the cycle, overruns, the watchdog, Ctrl-C."""

import _thread
import time

import numpy as np
import pytest

from app.control.loop import Mode
from app.control.scheduling import Scheduling
from app.control.start_pose import move_to
from app.control.thread import ControlThread
from tests.app.control.conftest import make_loop


def sim_thread(stuck_s=10.0, **settings):
    loop, clock, dev, ref = make_loop(**settings)
    thread = ControlThread(loop, world_step=dev.step_world, stuck_wall_s_simulated=stuck_s)
    return thread, loop, clock, dev, ref


def test_runs_the_cycles_asked_for_and_a_second_run_keeps_the_schedule():
    thread, loop, _, _, _ = sim_thread()
    times = []
    thread.add_listener(lambda rec: times.append(rec.time_s))
    assert thread.run(cycles=4) == 4
    assert thread.run(cycles=3) == 3
    np.testing.assert_allclose(times, np.arange(7) * loop.settings.period_s, atol=1e-12)
    assert not thread._thread.is_alive()


def test_until_ends_the_run_after_the_listeners_saw_the_cycle():
    thread, loop, _, _, ref = sim_thread()
    seen = []
    thread.add_listener(seen.append)
    loop.submit("set_reference", ref)
    loop.submit("start")
    ran = thread.run(until=lambda rec: rec.commanded and len(seen) >= 5)
    assert ran == len(seen) == 5 and seen[-1].mode is Mode.RUNNING


def test_the_world_steps_before_the_cycle_and_is_not_counted_in_it():
    """A plant whose physics costs 30 ms a period: the records carry it as sim_ms, and the
    cycle's stages (detect, estimate, control) do not contain it."""
    thread, loop, _, dev, ref = sim_thread()
    real_advance = dev.plant.advance_to

    def slow_advance(t):
        if t > dev.plant.time_s:
            time.sleep(0.03)
        real_advance(t)

    dev.plant.advance_to = slow_advance
    loop.submit("set_reference", ref)
    loop.submit("start")
    records = []
    thread.add_listener(records.append)
    thread.run(cycles=8)
    running = [r for r in records[1:] if r.commanded]
    assert running
    for rec in running:
        assert rec.sim_ms >= 25.0
        assert rec.timings_ms["control"] < 25.0
        assert rec.read_ms < 25.0          # the frame was taken in the world's step


def test_a_cycle_slower_than_the_period_is_an_overrun_on_the_simulated_clock_too():
    thread, _, _, _, _ = sim_thread(rate_hz=50.0)          # 20 ms periods
    slow = {"left": 3}

    def listener(_rec):
        if slow["left"]:
            slow["left"] -= 1
            time.sleep(0.03)

    thread.add_listener(listener)
    thread.run(cycles=10)
    assert thread.latest().overruns == 3


def test_a_slow_host_does_not_fault_a_run_on_the_simulated_clock():
    """Time stands still while the cycle runs: 0.4 s of wall time in one cycle endangers no
    simulated robot, and is no fault (on a real-time clock, three periods would be)."""
    thread, loop, _, dev, ref = sim_thread(rate_hz=20.0)
    real_read = dev.camera.read
    slow = {"at": 5}

    def read(timeout_s):
        slow["at"] -= 1
        if slow["at"] == 0:
            time.sleep(0.4)
        return real_read(timeout_s)

    loop.camera.read = read
    loop.submit("set_reference", ref)
    loop.submit("start")
    records = []
    thread.add_listener(records.append)
    thread.run(cycles=12)
    assert all(r.mode is Mode.RUNNING for r in records)


def test_the_watchdog_holds_and_faults_a_headless_run_whose_cycle_is_stuck():
    thread, loop, clock, dev, ref = sim_thread(stuck_s=0.15, rate_hz=20.0)
    real_read = dev.camera.read
    stuck = {"at": 5}

    def read(timeout_s):
        stuck["at"] -= 1
        if stuck["at"] == 0:
            time.sleep(0.4)                 # a driver stuck in I/O, once
        return real_read(timeout_s)

    loop.camera.read = read
    loop.submit("set_reference", ref)
    loop.submit("start")
    records = []
    thread.add_listener(records.append)
    thread.run(cycles=60, until=lambda rec: rec.mode is Mode.FAULT)
    assert records[-1].mode is Mode.FAULT
    assert "has not finished a cycle" in records[-1].message
    np.testing.assert_allclose(dev.actuator.accepted(), dev.plant.motor_m, atol=1e-9)


def test_ctrl_c_while_a_run_waits_holds_the_robot_and_is_raised():
    thread, loop, _, dev, ref = sim_thread()
    loop.submit("set_reference", ref)
    loop.submit("start")
    count = {"n": 0}

    def interrupt_after_ten(_rec):
        count["n"] += 1
        if count["n"] == 10:
            _thread.interrupt_main()

    thread.add_listener(interrupt_after_ten)
    with pytest.raises(KeyboardInterrupt):
        thread.run(cycles=10_000)
    assert not thread._thread.is_alive()
    assert count["n"] < 10_000
    np.testing.assert_allclose(dev.actuator.accepted(), dev.plant.motor_m, atol=1e-9)


def test_a_failing_world_step_faults_the_loop_and_the_thread_goes_on():
    thread, loop, _, dev, ref = sim_thread()
    calls = {"n": 0}
    real_step = dev.step_world

    def step(t):
        calls["n"] += 1
        if calls["n"] == 4:
            raise RuntimeError("the rod diverged")
        real_step(t)

    thread.world_step = step
    loop.submit("set_reference", ref)
    loop.submit("start")
    records = []
    thread.add_listener(records.append)
    thread.run(cycles=8)
    assert len(records) == 8
    faults = [r for r in records if r.mode is Mode.FAULT]
    assert faults and "the simulated world failed: RuntimeError: the rod diverged" in \
        faults[0].message


def test_the_ramp_to_a_start_pose_is_paced_one_command_a_period_under_the_speed_limit():
    _, clock, dev, _ = make_loop()
    speed, period = 0.02, 0.1
    sent = []
    real_command = dev.actuator.command

    def command(setpoint):
        sent.append((clock.now(), np.array(setpoint)))
        return real_command(setpoint)

    dev.actuator.command = command
    start = dev.actuator.accepted().copy()
    target = np.array([[0.12, 0.10, 0.11], [0.09, 0.12, 0.10]])
    move_to(dev.actuator, target, speed, clock, period, scheduling=Scheduling())
    times = np.array([t for t, _ in sent])
    np.testing.assert_allclose(np.diff(times), period, atol=1e-9)
    steps = np.diff(np.array([start] + [s for _, s in sent]), axis=0)
    assert np.max(np.abs(steps)) <= speed * period + 1e-12
    np.testing.assert_allclose(sent[-1][1], target)


def test_a_stop_ends_the_ramp_with_a_device_error():
    _, clock, dev, _ = make_loop()
    from app.control.start_pose import StartPoseRamp
    from drivers.interfaces import DeviceError

    ramp = StartPoseRamp(dev.actuator, np.full((2, 3), 0.2), 0.02, clock, 0.1)
    thread = ControlThread(ramp)
    thread.add_listener(lambda rec: thread.stop_now() if rec.time_s >= 0.3 else None)
    thread.run(until=lambda _rec: ramp.done)
    assert isinstance(ramp.error, DeviceError) and "stopped" in str(ramp.error)
    assert np.all(dev.actuator.accepted() < 0.1)      # it did not get there
