"""What the scheduler runs, and the one place a control thread is built.

Every run that moves a robot paces its work on a ControlThread: the app's loop, an experiment's
and a task's loop, the ramp to the start lengths (app.control.start_pose.StartPoseRamp) and the
camera calibration's poses (app.runs.camera_calibration_run.PoseObservation). On the wall clock
(hardware, the twin, the app) each of them gets the same real-time priority as the app's
control thread (`app.realtime_priority`): on a two-core PC that also runs a browser, a run
without it faulted on a slow bus where the same run under SCHED_FIFO passed (issue 31). On the
simulated clock no time passes while a cycle runs, so no priority is asked for.

Where the priority is refused (no permission), the thread says so once, at its start, through
`say` (the headless commands print it; the app shows it in its status panel).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from app.control.thread import ControlThread
from drivers.interfaces import TendonActuator


@runtime_checkable
class Runnable(Protocol):
    """What a ControlThread paces (app.control.loop.ControlLoop, StartPoseRamp,
    PoseObservation): a clock (app.control.clock), `settings.period_s`, the actuator that a Stop
    or the watchdog holds, one cycle a step() (its record or None), the operator's commands
    (submit: "stop" at least) and a fault from outside the cycle (the watchdog's, a crash)."""

    clock: object
    settings: object
    actuator: TendonActuator

    def step(self): ...

    def submit(self, command: str, payload=None) -> None: ...

    def fault(self, reason: str) -> None: ...


@dataclass(frozen=True)
class Scheduling:
    """How control threads are scheduled in this run. realtime_priority: SCHED_FIFO priority
    asked for on the wall clock (0: normal scheduling)."""

    realtime_priority: int = 0

    @classmethod
    def from_config(cls, cfg) -> Scheduling:
        return cls(int(cfg.app.realtime_priority))


def control_thread(runnable: Runnable, scheduling: Scheduling,
                   world_step: Callable[[float], None] | None = None,
                   say: Callable[[str], None] | None = None) -> ControlThread:
    """A ControlThread for runnable: on the wall clock at scheduling's real-time priority, on
    the simulated clock at normal scheduling. say(text): told once, when the thread starts,
    that the priority asked for was refused and why (None: not told)."""
    if not isinstance(runnable, Runnable):
        raise TypeError(f"{type(runnable).__name__} is not something the scheduler can run "
                        "(app.control.scheduling.Runnable)")
    wall = getattr(runnable.clock, "real_time", True)
    priority = scheduling.realtime_priority if wall else 0
    thread = ControlThread(runnable, realtime_priority=priority, world_step=world_step)
    if say is not None and priority:
        thread.on_scheduled = lambda got: None if got.startswith("real-time") else say(
            f"control thread: {got}")
    return thread


def say_on_stderr(text: str) -> None:
    """A headless command's `say`: the line on stderr, beside its progress."""
    print(text, file=sys.stderr, flush=True)


def say_once(say: Callable[[str], None]) -> Callable[[str], None]:
    """say, for a run of several threads (one a pose): each message told once."""
    told: set[str] = set()

    def once(text: str) -> None:
        if text not in told:
            told.add(text)
            say(text)
    return once
