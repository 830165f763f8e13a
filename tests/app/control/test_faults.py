"""The control thread cannot die and Stop always reaches the actuator: faults from listeners,
queued calls and drivers, an out-of-band Stop while a camera read hangs, the watchdog, the task
latch. Through the project's own interfaces, on the simulated devices."""

import time

import numpy as np

from app.control.loop import UNKNOWN_STATE, Mode
from app.tasks.sequencer import Step, TaskSequencer, TaskState
from tests.app.control.conftest import CountingActuator, HangingCamera, make_thread
from tests.app.waiting import wait_for


def running_thread(rate_hz=20.0):
    thread, dev, ref = make_thread(rate_hz)
    thread.loop.actuator = CountingActuator(thread.loop.actuator)
    thread.loop.camera = HangingCamera(thread.loop.camera)
    thread.start()
    thread.submit("set_reference", ref)
    thread.submit("start")
    assert wait_for(lambda: thread.latest().record is not None
                    and thread.latest().record.commanded, 10)
    return thread


def test_a_failing_listener_faults_the_loop_which_keeps_running():
    thread = running_thread()
    try:
        def bad(_rec):
            raise RuntimeError("plot broke")

        thread.add_listener(bad)
        assert wait_for(lambda: thread.latest().record.mode is Mode.FAULT, 5)
        assert "listener" in thread.latest().record.message
        assert "plot broke" in thread.latest().record.message
        cycles = thread.latest().cycles
        assert wait_for(lambda: thread.latest().cycles > cycles + 5, 5)   # still alive
    finally:
        thread.shutdown()


def test_a_failing_queued_call_faults_the_loop():
    thread = running_thread()
    try:
        thread.call_in_loop(lambda: 1 / 0)
        assert wait_for(lambda: thread.latest().record.mode is Mode.FAULT, 5)
        assert "ZeroDivisionError" in thread.latest().record.message
    finally:
        thread.shutdown()


def test_actuator_errors_fault_and_a_failing_hold_says_the_state_is_unknown():
    thread = running_thread()
    act = thread.loop.actuator
    try:
        act.raise_on_command = True
        assert wait_for(lambda: thread.latest().record.mode is Mode.FAULT, 5)
        assert "bus unplugged" in thread.latest().record.message
        assert UNKNOWN_STATE not in thread.latest().record.message
        thread.submit("start")
        act.raise_on_hold = True
        assert wait_for(lambda: UNKNOWN_STATE in (thread.latest().record.message or ""), 5)
        assert thread.latest().record.mode is Mode.FAULT
        assert thread._thread.is_alive()
    finally:
        act.raise_on_hold = False
        thread.shutdown()


def test_stop_reaches_the_actuator_while_a_camera_read_hangs_and_nothing_moves_after():
    thread = running_thread(rate_hz=5.0)      # the hang stays shorter than the watchdog's 0.6 s
    act, cam = thread.loop.actuator, thread.loop.camera
    try:
        cam.gate.clear()                      # the next read hangs
        time.sleep(0.2)
        commands_before = len(act.commands)
        t0 = time.monotonic()
        assert thread.stop_now() is None
        assert act.holds and act.holds[-1] - t0 < 0.5   # held now, while the read still hangs
        cam.gate.set()
        assert wait_for(lambda: thread.latest().record.mode is Mode.HOLDING, 5)
        time.sleep(0.3)
        assert len(act.commands) == commands_before            # no command after the Stop
    finally:
        cam.gate.set()
        thread.shutdown()


def test_watchdog_reports_a_stuck_cycle_holds_and_faults():
    thread = running_thread(rate_hz=20.0)
    act, cam = thread.loop.actuator, thread.loop.camera
    try:
        cam.gate.clear()
        t0 = time.monotonic()
        assert wait_for(lambda: thread.stuck is not None, 2)
        assert time.monotonic() - t0 < 1.0          # 3 periods of 50 ms, well before the hang ends
        assert "has not finished a cycle" in thread.stuck
        assert act.holds and act.holds[-1] > t0
        commands = len(act.commands)
        cam.gate.set()
        assert wait_for(lambda: thread.latest().record.mode is Mode.FAULT, 5)
        assert "has not finished a cycle" in thread.latest().record.message
        time.sleep(0.3)
        assert len(act.commands) == commands
        assert thread.stuck is None
    finally:
        cam.gate.set()
        thread.shutdown()


def test_stop_during_a_gripper_wait_is_latched():
    thread, dev, ref = make_thread(20.0)
    loop = thread.loop
    here = loop.model.features_of_lengths(loop.model.retracted_lengths())
    steps = [Step("here", here, threshold_px=50, threshold_mm=50, action="wait", wait_s=1.0),
             Step("next", ref, timeout_s=30)]
    seq = TaskSequencer(steps, thread)
    thread.add_listener(lambda rec: seq.on_cycle(rec, loop.clock.now(), loop.bend))
    thread.start()
    try:
        seq.run()
        assert wait_for(lambda: seq._phase == "hold", 10)
        thread.stop_now()
        assert wait_for(lambda: seq.state is TaskState.PAUSED, 5)
        time.sleep(1.5)                       # past the wait: the next waypoint must not start
        assert seq.index == 0 and seq.state is TaskState.PAUSED
        assert thread.latest().record.mode is Mode.HOLDING
        seq.run()              # the operator runs it again: the interrupted waypoint, then on
        assert wait_for(lambda: seq.index == 1, 10)
        assert wait_for(lambda: thread.latest().record.mode is Mode.RUNNING
                        and np.array_equal(thread.latest().record.reference, ref), 5)
    finally:
        thread.shutdown()


def test_a_camera_read_that_hangs_misses_its_deadline_and_the_loop_faults_in_time():
    from app.devices.deadline_camera import DeadlineCamera

    thread, dev, ref = make_thread(20.0)
    hanging = HangingCamera(thread.loop.camera)
    thread.loop.camera = DeadlineCamera(hanging)
    actuator = thread.loop.actuator = CountingActuator(thread.loop.actuator)
    thread.start()
    try:
        thread.submit("set_reference", ref)
        thread.submit("start")
        assert wait_for(lambda: thread.latest().record is not None
                        and thread.latest().record.commanded, 10)
        hanging.gate.clear()
        t0 = time.monotonic()
        assert wait_for(lambda: thread.latest().record.mode is Mode.FAULT, 5)
        # One period to the next read and one read deadline (50 ms each here), not the hang,
        # which lasts until the test ends it; `make bench-faults` measures the time itself.
        assert time.monotonic() - t0 < 1.0
        assert "no camera frame" in thread.latest().record.message
        assert thread.stuck is None                 # the loop never hung: no watchdog needed
        commands = len(actuator.commands)
        time.sleep(0.3)
        assert len(actuator.commands) == commands
        hanging.gate.set()
        assert wait_for(lambda: thread.latest().record.frame_time_s is not None, 5)
        assert thread.latest().record.mode is Mode.FAULT   # nothing resumes by itself
    finally:
        hanging.gate.set()
        thread.shutdown()


def test_a_camera_that_raises_faults_the_loop():
    from app.devices.deadline_camera import DeadlineCamera

    class Broken:
        intrinsics = None

        def read(self, timeout_s):
            raise OSError("USB cable pulled")

    thread, dev, ref = make_thread(20.0)
    thread.loop.camera = DeadlineCamera(Broken())
    thread.start()
    try:
        thread.submit("set_reference", ref)
        thread.submit("start")
        assert wait_for(lambda: thread.latest().record is not None
                        and thread.latest().record.mode is Mode.FAULT, 5)
        assert "USB cable pulled" in thread.latest().record.message
    finally:
        thread.shutdown()


def test_a_latched_device_error_is_named_even_when_the_loop_has_faulted_already():
    """A fault that persists keeps its first message, but a servo's latched hardware error
    that comes after another fault is named: Recover is what ends it."""
    from drivers.interfaces import LatchedFault
    from tests.app.control.conftest import make_loop, run

    loop, clock, dev, _ = make_loop()
    run(loop, clock, 3)
    loop.submit("fault", "section 2 cannot reach its reference")
    run(loop, clock, 2, start=3)
    assert loop.mode is Mode.FAULT and loop.message.startswith("section 2 cannot reach")

    def overloaded():
        raise LatchedFault("servo 4 (section 2, tendon 1): hardware error: overload (latched)")

    dev.actuator.poll = overloaded
    run(loop, clock, 2, start=5)
    assert "hardware error: overload" in loop.message
    dev.actuator.poll = lambda: (_ for _ in ()).throw(OSError("bus unplugged"))
    run(loop, clock, 2, start=7)
    assert "hardware error: overload" in loop.message       # kept: a plain error does not win


def test_a_start_queued_before_a_stop_never_clears_that_stops_latch():
    """Start pressed a moment before Stop (two browsers), both drained by one cycle: the Start
    is refused as overtaken and the actuator is never resumed, so the latch the out-of-band
    Stop set is not cleared in between (before, the Start resumed it and the Stop latched it
    again in the same cycle)."""
    from tests.app.control.conftest import make_loop, run

    loop, clock, dev, ref = make_loop()
    resumes = []
    real_resume = dev.actuator.resume
    dev.actuator.resume = lambda: (resumes.append(clock.now()), real_resume())[1]
    loop.submit("set_reference", ref)
    run(loop, clock, 2)
    loop.submit("start")                 # the second browser's Start ...
    loop.submit("stop")                  # ... overtaken by the operator's Stop
    dev.actuator.latch()                 # as stop_now latches after queueing
    run(loop, clock, 3, start=2)
    assert resumes == []
    assert loop.mode is not Mode.RUNNING
    assert dev.actuator.command(dev.actuator.accepted()).held        # still latched
    loop.submit("start")                 # a Start after the Stop is applied
    run(loop, clock, 2, start=5)
    assert len(resumes) == 1 and loop.mode is Mode.RUNNING
