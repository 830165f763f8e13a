"""The one control-thread factory (app.control.scheduling): every runnable gets the run's
real-time priority on the wall clock and none on the simulated clock; what is not runnable is
refused; a refused priority is told once."""

import pytest

from app.control.clock import SimClock, WallClock
from app.control.scheduling import Runnable, Scheduling, control_thread, say_once
from app.control.start_pose import StartPoseRamp
from tests.app.control.conftest import make_loop


def test_every_runnable_gets_the_runs_priority_on_the_wall_clock_only():
    loop, _, dev, _ = make_loop()
    assert isinstance(loop, Runnable)
    assert control_thread(loop, Scheduling(50)).realtime_priority == 0      # simulated clock
    ramp = StartPoseRamp(dev.actuator, dev.actuator.accepted(), 0.02, WallClock(), 0.05)
    assert isinstance(ramp, Runnable)
    assert control_thread(ramp, Scheduling(50)).realtime_priority == 50
    ramp_sim = StartPoseRamp(dev.actuator, dev.actuator.accepted(), 0.02, SimClock(), 0.05)
    assert control_thread(ramp_sim, Scheduling(50)).realtime_priority == 0


def test_what_is_not_runnable_is_refused_by_name():
    class NotALoop:
        clock = WallClock()

    with pytest.raises(TypeError, match="NotALoop is not something the scheduler can run"):
        control_thread(NotALoop(), Scheduling(50))


def test_a_refused_priority_is_told_once_and_a_granted_one_not_at_all():
    told = []
    ramp = StartPoseRamp(None, [[0.1]], 0.02, WallClock(), 0.05)
    thread = control_thread(ramp, Scheduling(50), say=say_once(told.append))
    thread.on_scheduled("normal scheduling: real-time priority 50 not permitted for this user")
    thread.on_scheduled("normal scheduling: real-time priority 50 not permitted for this user")
    thread.on_scheduled("real-time (SCHED_FIFO, priority 50)")
    assert told == ["control thread: normal scheduling: real-time priority 50 not permitted "
                    "for this user"]
