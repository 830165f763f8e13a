"""The background control thread on the wall clock: same loop, commands through the queue."""


import numpy as np

from app.control.loop import Mode
from tests.app.control.conftest import make_thread
from tests.app.waiting import wait_for


def test_runs_servoes_and_stop_holds():
    thread, dev, ref = make_thread()
    seen = []
    thread.add_listener(lambda rec: seen.append(rec.mode))
    thread.start()
    try:
        assert wait_for(lambda: thread.latest().cycles >= 3)
        assert thread.latest().record.mode is Mode.IDLE
        thread.submit("set_reference", ref)
        thread.submit("start")
        assert wait_for(lambda: thread.latest().record.mode is Mode.RUNNING)
        assert wait_for(lambda: thread.latest().record.commanded)
        moving = dev.actuator.accepted().copy()
        assert wait_for(lambda: not np.array_equal(dev.actuator.accepted(), moving))
        thread.submit("stop")
        assert wait_for(lambda: thread.latest().record.mode is Mode.HOLDING)
        held = dev.actuator.accepted().copy()
        n = thread.latest().cycles
        assert wait_for(lambda: thread.latest().cycles >= n + 5)
        np.testing.assert_array_equal(dev.actuator.accepted(), held)
        assert thread.latest().achieved_rate_hz > 0
        assert Mode.RUNNING in seen and Mode.HOLDING in seen
    finally:
        thread.shutdown()


def test_a_failing_listener_does_not_stop_the_loop():
    thread, _, _ = make_thread()

    def broken(_rec):
        raise RuntimeError("UI gone")

    thread.add_listener(broken)
    thread.start()
    try:
        assert wait_for(lambda: thread.latest().cycles >= 5)
    finally:
        thread.shutdown()
    assert not thread._thread.is_alive()


def test_flush_calls_returns_once_what_was_queued_has_run():
    """What the operator queued before (an Abort) has run when flush_calls returns: a
    recording stopped then has it. No thread, or a stuck one, is a False in bounded time."""
    import time

    from tests.app.control.conftest import HangingCamera

    thread, _, _ = make_thread()
    assert not thread.flush_calls(timeout_s=0.1)       # not started
    hanging = HangingCamera(thread.loop.camera)
    thread.loop.camera = hanging
    ran = []
    thread.start()
    try:
        thread.call_in_loop(lambda: ran.append("abort"))
        assert thread.flush_calls(timeout_s=2.0)
        assert ran == ["abort"]
        hanging.gate.clear()                           # the next read hangs
        assert wait_for(lambda: thread.stuck, 2)      # the watchdog saw the cycle hang
        tic = time.monotonic()
        assert not thread.flush_calls(timeout_s=0.2)
        assert time.monotonic() - tic < 1.0
    finally:
        hanging.gate.set()
        thread.shutdown()
    assert not thread.flush_calls(timeout_s=0.1)       # ended
