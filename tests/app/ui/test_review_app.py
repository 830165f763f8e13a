"""The review's player (app.ui.review_app), without a browser: Play at 1x and 4x moves through the
recording at that many seconds of the run a second of wall time, and stops at its end."""

import time

from app.runs.recorded_run import RecordedRun
from app.ui.review_app import ReviewApp
from tests.app.runs.conftest import record_faulting_run
from tests.app.waiting import wait_for


def test_play_goes_at_1x_and_4x_and_stops_at_the_end(tmp_path):
    path = tmp_path / "run.mcap"
    record_faulting_run(path, running_cycles=60, covered_cycles=13)     # 7.2 s
    with RecordedRun(path) as run:
        app = ReviewApp(run, port=0)
        try:
            for speed, wall_s in (("1x", 1.5), ("4x", 1.0)):
                app.jump(0.0)
                app.speed.value = speed
                t0 = time.monotonic()
                app.play()
                time.sleep(wall_s)
                played = app.slider.value
                elapsed = time.monotonic() - t0
                factor = float(speed[:-1])
                print(f"{speed}: {played:.2f} s of the run in {elapsed:.2f} s")
                # Never ahead of the wall clock's pace; behind it by at most the player's
                # period and a busy machine's delay.
                assert played <= factor * elapsed + 0.001         # (the slider's 1 ms rounding)
                assert played >= factor * (wall_s - 0.5), played
                assert app.index == run.index_at(played) or app.index == run.index_at(
                    app.slider.value)
            # At 4x the rest is over in about 1.4 s: it stops there, on the last cycle.
            assert wait_for(lambda: app.pause_button.disabled, 10)
            assert app.slider.value == run.duration_s
            assert app.index == len(run.servo) - 1 and app.play_button.disabled is False
        finally:
            app.close()
