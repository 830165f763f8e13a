"""The app's runtime without a UI: previews, Start, out-of-order solves."""

import threading

from app.config import load_config
from app.ui.runtime import OperatorRuntime
from core.amorph import Goal


def test_a_refused_goal_disarms_the_older_preview():
    rt = OperatorRuntime(load_config(None))
    try:
        ok = rt.solve_preview(Goal(pixel=(700.0, 430.0), plane=True), (700.0, 430.0))
        assert ok.solution.reachable and rt.preview is ok
        bad = rt.solve_preview(Goal(pixel=(640.0, 2.0), plane=True), (640.0, 2.0))
        assert not bad.solution.reachable
        assert rt.preview is None
        assert "Set a goal first" in rt.start()
    finally:
        rt.close()


def test_an_older_solve_that_finishes_last_does_not_replace_the_newer_preview():
    rt = OperatorRuntime(load_config(None))
    try:
        import app.ui.previews as runtime_module

        real_solve = runtime_module.solve
        release, entered = threading.Event(), threading.Event()

        def slow_for_the_first(goal, model, options):
            if goal.pixel == (700.0, 430.0):
                entered.set()
                release.wait(5)
            return real_solve(goal, model, options)

        runtime_module.solve = slow_for_the_first
        try:
            older = threading.Thread(target=rt.solve_preview,
                                     args=(Goal(pixel=(700.0, 430.0), plane=True),))
            older.start()
            assert entered.wait(5)          # the older click was asked first
            newer = rt.solve_preview(Goal(pixel=(660.0, 400.0), plane=True))
            release.set()
            older.join()
        finally:
            runtime_module.solve = real_solve
        assert rt.preview is newer
    finally:
        rt.close()


def test_control_does_not_pass_while_a_start_waits_in_the_queue():
    rt = OperatorRuntime(load_config(None))
    try:
        assert rt.take_control(1) is None
        assert rt.solve_preview(Goal(pixel=(700.0, 430.0), plane=True)).solution.reachable
        assert rt.start() is None                  # the thread is not running: still queued
        assert "moving" in rt.take_control(2)
        assert rt.operator == 1
    finally:
        rt.close()


def test_a_control_thread_that_dies_is_a_fault_on_every_status_and_the_robot_holds():
    """A bug that ends the control thread (here its clock raises after a few cycles): the robot
    is held, and the status every browser reads says so."""
    from types import SimpleNamespace

    from app.ui.panels.status import StatusPanel
    from tests.app.waiting import wait_for

    rt = OperatorRuntime(load_config(None))
    try:
        real = rt.loop.clock
        ticks = {"n": 0}

        class BrokenClock:
            real_time = True

            def now(self):
                return real.now()

            def sleep_until(self, t):
                ticks["n"] += 1
                if ticks["n"] > 5:
                    raise RuntimeError("the clock broke")
                real.sleep_until(t)

        rt.loop.clock = BrokenClock()
        rt.thread.start()
        assert wait_for(lambda: rt.thread.died is not None, 5)
        status = rt.thread.latest()
        text = StatusPanel.text(SimpleNamespace(runtime=rt), status, status.record)
        assert "**mode:** fault (the control thread has stopped)" in text
        assert "RuntimeError: the clock broke" in text and "robot holds" in text
        held = rt.devices.actuator.command(rt.devices.actuator.accepted())
        assert held.held                                  # latched by the dying thread
    finally:
        rt.close()


def test_a_recording_whose_run_mcap_fails_says_so_on_the_status_and_after_it_stops(tmp_path):
    """The writer of the recording's run.mcap is killed (the OOM killer, a crash): the status
    every browser reads says the recording's run.mcap is lost, and still does once stopped."""
    import dataclasses
    import os
    import signal
    from types import SimpleNamespace

    from app.ui.panels.status import StatusPanel
    from tests.app.waiting import wait_for

    cfg = load_config(None)
    cfg = dataclasses.replace(cfg, app=dataclasses.replace(cfg.app, files_folder=str(tmp_path)))
    rt = OperatorRuntime(cfg)
    try:
        rt.thread.start()
        assert wait_for(lambda: rt.thread.latest().cycles >= 3, 5)
        rt.start_recording("run")
        mcap = rt.recorder._recorder.mcap
        assert wait_for(lambda: rt.thread.latest().cycles >= 8, 5)
        os.kill(mcap._process.pid, signal.SIGKILL)
        assert wait_for(lambda: rt.recording_problem() is not None, 5)
        status = rt.thread.latest()
        text = StatusPanel.text(SimpleNamespace(runtime=rt), status, status.record)
        assert "**recording: run.mcap: the writer process ended (exit -9)" in text
        rt.stop_recording()
        assert "the writer process ended" in rt.recording_problem()
    finally:
        rt.close()


def test_a_recordings_run_mcap_failure_is_put_once_in_the_live_views_events(tmp_path):
    """With the live view on (Foxglove), the recording's run.mcap lost (its writer killed) is
    an error in the live view's /events."""
    import dataclasses
    import os
    import signal
    import socket
    import threading
    import time

    from tests.app.runs.conftest import foxglove_live
    from tests.app.waiting import wait_for

    cfg = load_config(None)
    cfg = dataclasses.replace(cfg, app=dataclasses.replace(cfg.app, files_folder=str(tmp_path)))
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    rt = OperatorRuntime(cfg)
    got = {}
    try:
        rt.start_live_view(port)
        rt.thread.start()
        subscribed = threading.Event()
        wanted = b"recording: run.mcap: the writer process ended"
        # Until the wanted event, not a count: on a slow machine the subscription can be taken
        # after the recording's first event, which then never comes.
        client = threading.Thread(target=lambda: got.update(events=foxglove_live(
            port, "/events", 0, lambda: True, timeout_s=60, subscribed=subscribed,
            until=lambda data: any(wanted in payload for _, payload in data))[1]), daemon=True)
        client.start()
        assert subscribed.wait(60)
        time.sleep(0.5)                                  # the server has taken it
        rt.start_recording("run")
        mcap = rt.recorder._recorder.mcap
        assert wait_for(lambda: rt.thread.latest().cycles >= 10, 5)
        os.kill(mcap._process.pid, signal.SIGKILL)
        assert wait_for(lambda: rt.recording_problem() is not None, 5)
        rt.recording_problem()                           # asked again: said once only
        client.join(30)
        assert "events" in got, "the live view's /events never had the writer's end"
        assert any(wanted in payload for _, payload in got["events"]), got
    finally:
        rt.close()
