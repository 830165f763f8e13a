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
