"""The task sequencer on the one control loop (simulated clock): switching, timeout, step,
stop and abort."""

import numpy as np
import pytest

from app.config import load_config
from app.config.robot_model import model_from_config
from app.control.clock import SimClock
from app.control.loop import ControlLoop, LoopSettings
from app.devices.sim import make_sim_devices
from app.tasks.sequencer import Step, TaskSequencer, TaskState

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock


def setup(steps_lengths, timeout_s=20.0):
    cfg = load_config(None)
    model = model_from_config(cfg)
    clock = SimClock()
    dev = make_sim_devices(cfg, model, clock.now)
    loop = ControlLoop(model, dev.camera, dev.actuator, clock, LoopSettings())
    steps = [Step(f"w{i}", model.features_of_lengths(np.array(l)), timeout_s=timeout_s)
             for i, l in enumerate(steps_lengths)]
    return TaskSequencer(steps, loop), loop, clock


def drive(seq, loop, clock, max_cycles=600):
    k = int(round(clock.now() / loop.settings.period_s))
    for _ in range(max_cycles):
        k += 1
        clock.sleep_until(k * loop.settings.period_s)
        seq.on_cycle(loop.step(), clock.now(), loop.bend)
        if seq.state is not TaskState.RUNNING:
            break


A = [[0.12, 0.15, 0.14], [0.15, 0.12, 0.13]]
B = [[0.14, 0.12, 0.13], [0.12, 0.14, 0.15]]


def test_switches_when_settled_and_finishes():
    seq, loop, clock = setup([A, B])
    seq.run()
    drive(seq, loop, clock)
    assert seq.state is TaskState.DONE and seq.message == "task finished"
    assert len(seq.errors_px) == 2 and all(e < 6.0 for e in seq.errors_px)


def test_timeout_pauses_and_says_so():
    seq, loop, clock = setup([A], timeout_s=1.0)
    seq.run()
    drive(seq, loop, clock)
    assert seq.state is TaskState.PAUSED and "timed out" in seq.message
    loop.step()                                 # the queued Stop applies at the next cycle
    assert loop.mode.value == "holding"


def test_step_runs_one_waypoint_then_pauses_and_stop_pauses_the_task():
    seq, loop, clock = setup([A, B])
    seq.step_once()
    drive(seq, loop, clock)
    assert seq.state is TaskState.PAUSED and seq.index == 1
    seq.run()
    drive(seq, loop, clock, max_cycles=5)
    loop.submit("stop")
    drive(seq, loop, clock, max_cycles=5)
    assert seq.state is TaskState.PAUSED and "stopped" in seq.message
    seq.abort()
    assert seq.state is TaskState.FAILED
