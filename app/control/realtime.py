"""Real-time scheduling for the app's threads: the control thread under SCHED_FIFO, as robot
control stacks do on Linux (ros2_control asks for SCHED_FIFO at priority 50 for its update loop),
and the threads that share the GIL with it just above normal priority.

Why: the operator's browser runs on the same PC. Where it renders WebGL on the CPU (no GPU, or a
remote desktop) it takes every core it can get, and a control thread at normal priority then
waits its turn for tens of milliseconds. Under SCHED_FIFO the control thread runs as soon as its
period is due, ahead of every normal-priority thread. The loop sleeps until its next period every
cycle, and the kernel's real-time throttling keeps 5 % of each core for the rest in any case.
"""

from __future__ import annotations

import contextlib
import os
import sys

# The app's other threads (image streaming, the web server and its callbacks) share the GIL with
# the control thread. At normal priority a browser rendering on the CPU can keep one of them off
# the CPU for tens of milliseconds while it holds the GIL, and the control thread waits for it
# (a priority inversion: the GIL has no priority inheritance). So they run real-time too, at the
# lowest priority: above every normal thread, below the control thread.
UI_THREAD_PRIORITY = 1

# The interpreter hands the GIL to a waiting thread after this long (CPython's default: 5 ms).
# A control thread that has just woken up for its cycle waits at most this for the UI's threads.
GIL_SWITCH_INTERVAL_S = 0.001


def request_realtime(priority: int) -> str:
    """Put the calling thread under SCHED_FIFO at `priority` (1-99; 0: leave it as it is).

    Returns what it did, for the operator: the policy in force, or why it could not and how to
    allow it. Never raises: normal scheduling works, only with more jitter under load.
    """
    if priority == 0:
        return "normal scheduling (app.realtime_priority = 0)"
    if not hasattr(os, "sched_setscheduler"):
        return f"normal scheduling (no real-time scheduling on {sys.platform})"
    try:
        # pid 0 is the calling thread (Linux schedules threads, not processes).
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        return (f"normal scheduling: real-time priority {priority} not permitted for this user "
                f"(allow it with `rtprio {priority}` in /etc/security/limits.conf, or "
                "`setcap cap_sys_nice+ep` on the Python binary; or set app.realtime_priority = 0 "
                "to silence this)")
    except OSError as exc:
        return f"normal scheduling: SCHED_FIFO {priority} refused ({exc.strerror})"
    return f"real-time (SCHED_FIFO, priority {priority})"


@contextlib.contextmanager
def threads_started_here_realtime(priority: int):
    """Threads started inside this block (and the threads they start) run under SCHED_FIFO at
    `priority`: Linux threads inherit their creator's policy. The calling thread gets its own
    policy back on leaving. Does nothing where that is not permitted or priority is 0."""
    if priority == 0 or not hasattr(os, "sched_setscheduler"):
        yield
        return
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError:
        yield
        return
    try:
        yield
    finally:
        os.sched_setscheduler(0, policy, param)
