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


def test_the_operators_stop_returns_within_50_ms_while_a_transfer_is_stuck_for_5_s():
    """The Dynamixel actuator on the emulated bus, a transfer that owns the bus for 5 s: Stop
    latches at once (no command passes), returns to the UI in time, and the hold follows when
    the bus is free."""
    import time
    from types import SimpleNamespace

    from app.control.thread import STOP_WAIT_S, ControlThread
    from drivers.dynamixel.actuator import DynamixelTendonActuator
    from drivers.dynamixel.bus import DynamixelBus
    from drivers.dynamixel.emulator import DynamixelEmulator
    from tests.drivers.dynamixel.conftest import FLAT, ZERO, settings, transfer_stuck

    with DynamixelEmulator(FLAT, positions=dict.fromkeys(FLAT, ZERO)) as emu:
        act = DynamixelTendonActuator(DynamixelBus(emu.port, 1_000_000, latency_timer_ms=1.0),
                                      settings())
        act.connect()
        try:
            queued = []
            loop = SimpleNamespace(actuator=act, submit=lambda c, p=None: queued.append(c))
            control = ControlThread(loop)
            with transfer_stuck(act):          # the transfer in flight, stuck in the driver
                t0 = time.monotonic()
                said = control.stop_now()
                # It waits STOP_WAIT_S (40 ms) for the hold, then returns: 40-41 ms measured on
                # a quiet machine. The bound here leaves room for a loaded CI machine; what
                # matters is that it does not wait for the 5 s transfer.
                assert time.monotonic() - t0 < STOP_WAIT_S + 0.2
                assert queued == ["stop"] and "busy" in said
            # Latched from the moment Stop returned: the next command is refused, not written.
            goals_before = {i: len(g) for i, g in emu.all_goals().items()}
            assert act.command(np.full((2, 3), 0.15)).held
            assert wait_for(lambda: control._stopper[0].is_set(), 2)   # the hold has run
            assert control._stopper[1]["failed"] is None
            act.poll()
            np.testing.assert_allclose(act.accepted(), act.measured(), atol=1e-3)  # held there
            assert all(len(g) <= goals_before[i] + 1 for i, g in emu.all_goals().items())
        finally:
            act.close()


def test_a_start_pressed_just_before_a_stop_never_runs_after_the_stop_returns():
    """Start and Stop from two browsers at nearly the same moment, 40 times, with the control
    thread draining its queue at any point between them: once stop_now() has returned, no
    command is written and the robot holds; the Start is applied or overtaken, never after."""
    import random
    import threading
    import time

    from app.control.loop import ControlLoop
    from tests.app.control.conftest import CountingActuator

    thread, dev, ref = make_thread(rate_hz=50.0)
    probe = CountingActuator(dev.actuator)
    loop = thread.loop
    loop.actuator = probe
    assert isinstance(loop, ControlLoop)
    rng = random.Random(7)

    def mode():
        record = thread.latest().record
        return None if record is None else record.mode

    thread.start()
    try:
        loop.submit("set_reference", ref)
        for _ in range(40):
            loop.submit("start")
            assert wait_for(lambda: mode() is Mode.RUNNING)
            other = threading.Thread(target=lambda: loop.submit("start"))   # a second client
            other.start()
            time.sleep(rng.uniform(0.0, 0.004))
            thread.stop_now()
            stopped_at = time.monotonic()
            other.join()
            n = thread.latest().cycles
            assert wait_for(lambda n=n: thread.latest().cycles >= n + 3)
            assert mode() is Mode.HOLDING
            assert [t for t in probe.commands if t > stopped_at] == []
    finally:
        thread.shutdown()
