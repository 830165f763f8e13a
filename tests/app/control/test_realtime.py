"""Real-time scheduling of the control thread: asked for on that thread only, and reported."""

import os
import threading

import pytest

from app.config import ConfigError, load_config, read_toml
from app.control.realtime import (
    UI_THREAD_PRIORITY,
    request_realtime,
    threads_started_here_realtime,
)
from app.ui.operator_app import OperatorApp
from tests.app.control.conftest import make_thread
from tests.app.waiting import wait_for

linux_only = pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="Linux scheduling")


def current_policy() -> str:
    """The calling thread's scheduling policy, by name."""
    return {os.SCHED_FIFO: "SCHED_FIFO", os.SCHED_RR: "SCHED_RR",
            os.SCHED_OTHER: "SCHED_OTHER"}.get(os.sched_getscheduler(0), "other")


def in_new_thread(fn):
    out = {}
    t = threading.Thread(target=lambda: out.update(result=fn()))
    t.start()
    t.join(5.0)
    return out["result"]


@linux_only
def test_priority_zero_leaves_the_thread_alone():
    said, policy = in_new_thread(lambda: (request_realtime(0), current_policy()))
    assert said.startswith("normal scheduling")
    assert policy == "SCHED_OTHER"


@linux_only
def test_fifo_applies_to_the_calling_thread_only():
    said, policy = in_new_thread(lambda: (request_realtime(10), current_policy()))
    if said.startswith("real-time"):
        assert policy == "SCHED_FIFO"
        assert "priority 10" in said
    else:   # an unprivileged user: it says so and how to allow it, and nothing changed
        assert "not permitted" in said or "refused" in said
        assert policy == "SCHED_OTHER"
    assert current_policy() == "SCHED_OTHER"   # the caller's own thread is untouched


@linux_only
def test_not_permitted_says_how_to_allow_it(monkeypatch):
    def refuse(*_args):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    said = request_realtime(50)
    assert said.startswith("normal scheduling")
    assert "limits.conf" in said and "app.realtime_priority = 0" in said


@linux_only
def test_control_thread_runs_under_what_it_reports():
    thread, _dev, _ref = make_thread()
    thread.realtime_priority = 20
    seen = []
    thread.add_listener(lambda _rec: seen.append(current_policy()))
    thread.start()
    try:
        said = thread.wait_scheduled()
        assert wait_for(lambda: len(seen) >= 2)
    finally:
        thread.shutdown()
    assert said is not None
    assert seen[-1] == ("SCHED_FIFO" if said.startswith("real-time") else "SCHED_OTHER")


@pytest.mark.parametrize("value", [100, -1])
def test_priority_out_of_range_names_the_key(tmp_path, value):
    path = tmp_path / "bad.toml"
    path.write_text(f"[app]\nrealtime_priority = {value}\n")
    with pytest.raises(ConfigError, match=r"app\.realtime_priority"):
        load_config(path)


def test_priority_must_be_an_integer(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('[app]\nrealtime_priority = "high"\n')
    with pytest.raises(ConfigError, match=r"app\.realtime_priority: expected an integer"):
        load_config(path)
    assert read_toml(path)["app"]["realtime_priority"] == "high"


def thread_policies() -> dict[int, tuple[int, int]]:
    """(policy, priority) of every thread of this process, by thread id."""
    out = {}
    for task in os.listdir("/proc/self/task"):
        tid = int(task)
        try:
            out[tid] = (os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority)
        except OSError:   # the thread ended meanwhile
            continue
    return out


def fifo_permitted() -> bool:
    return in_new_thread(lambda: request_realtime(1)).startswith("real-time")


@linux_only
def test_threads_started_in_the_block_inherit_fifo_and_the_caller_gets_its_policy_back():
    if not fifo_permitted():
        pytest.skip("SCHED_FIFO not permitted for this user")
    seen = {}
    before = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    with threads_started_here_realtime(3):
        t = threading.Thread(target=lambda: seen.update(
            policy=os.sched_getscheduler(0), priority=os.sched_getparam(0).sched_priority))
        t.start()
    t.join(5.0)
    assert seen == {"policy": os.SCHED_FIFO, "priority": 3}
    assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == before


@linux_only
def test_app_threads_run_below_the_control_thread():
    if not fifo_permitted():
        pytest.skip("SCHED_FIFO not permitted for this user")
    main_before = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    existing = set(thread_policies())
    app = OperatorApp(load_config(None), port=0)
    try:
        app.thread.wait_scheduled()
        control_tid = app.thread._thread.native_id
        assert wait_for(lambda: app.thread.latest().cycles > 2, 10)
        new = {tid: pol for tid, pol in thread_policies().items() if tid not in existing}
        assert new.pop(control_tid) == (os.SCHED_FIFO, 50)
        # The control thread's helpers share its priority: the watchdog, and the worker that
        # reads the camera for it (app.devices.deadline_camera).
        helpers = {t.native_id for t in threading.enumerate()
                   if t.name in ("control-watchdog", "camera-read") and t.native_id in new}
        assert len(helpers) == 2
        for tid in helpers:
            assert new.pop(tid) == (os.SCHED_FIFO, 50)
        assert app._ui_thread.native_id in new
        # The streaming thread and the web server's threads: real-time, at the lowest priority.
        assert set(new.values()) == {(os.SCHED_FIFO, UI_THREAD_PRIORITY)}
        assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == main_before
    finally:
        app.close()
