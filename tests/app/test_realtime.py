"""Real-time scheduling of the control thread: asked for on that thread only, and reported."""

import os
import threading

import pytest

from app.config import ConfigError, load_config, read_toml
from app.realtime import current_policy, request_realtime
from tests.app.test_control_thread import make_thread
from tests.app.waiting import wait_for

linux_only = pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="Linux scheduling")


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
