"""Follow and jog in a real browser (headless Chromium): tick Follow, Start once, move the goal
gizmo step by step and see the robot's reference follow each step while it keeps running; hold
a Jog button and see the goal move while it is held and stop when it is released; Stop holds at
once. Screenshots go to test-artifacts/browser/.

The gizmo's drag is played server-side (its position set and its update handler called, as a
drag's messages do): a pointer drag of a WebGL handle at Chromium's software frame rate here
(about one a second) would test the renderer, not the app. The jog is a real press and release
of the button: viser's hold messages come from the page."""

import time

import numpy as np

from app.control.loop import Mode
from core.camera_model import transform_points
from tests.app.ui.browser import ARTIFACTS, PAGE_MS, click_pixel
from tests.app.ui.test_browser import app_in_browser
from tests.app.waiting import wait_for


def test_follow_the_gizmo_jog_while_held_and_stop():
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    with app_in_browser() as (app, page):
        click_pixel(page, app, 700, 430)
        page.get_by_text("Follow", exact=True).click()
        page.get_by_text("Follow on").first.wait_for(timeout=PAGE_MS)
        page.get_by_role("button", name="Start").click()
        assert wait_for(lambda: app.thread.latest().record.mode is Mode.RUNNING, 30)

        # A drag of the gizmo: 12 steps of 2.5 mm along the camera's x, 0.25 s apart.
        start = np.asarray(app.preview.solution.goal_camera_m, float)
        references = []
        for k in range(1, 13):
            goal = start + np.array([0.0025 * k, 0.0, 0.0])
            app.scene.goal_gizmo.position = tuple(transform_points(app.scene.world_T_cam, goal))
            app.goal.on_gizmo(None)
            time.sleep(0.25)
            rec = app.thread.latest().record
            assert rec.mode is Mode.RUNNING              # no stop, no Start between the goals
            references.append(rec.reference.copy())
        moves = [np.max(np.abs(b - a)) for a, b in zip(references, references[1:], strict=False)]
        assert sum(m > 0 for m in moves) >= 8            # the reference moved with the drag
        page.get_by_text("Following").first.wait_for(timeout=PAGE_MS)
        dragged = app.preview.solution.goal_camera_m
        np.testing.assert_allclose(dragged, start + [0.03, 0.0, 0.0], atol=1e-6)

        # Jog +X held for about 2 s at 10 mm/s, then released.
        page.get_by_text("Jog", exact=True).click()
        button = page.get_by_role("button", name="Jog +X")
        button.wait_for(timeout=PAGE_MS)
        button.hover()
        page.mouse.down()
        assert wait_for(lambda: app.preview.solution.goal_camera_m[0] > dragged[0] + 0.004, 30)
        time.sleep(1.0)
        page.mouse.up()
        time.sleep(1.0)                                 # messages in flight land
        released = np.asarray(app.preview.solution.goal_camera_m, float)
        assert released[0] > dragged[0] + 0.004
        time.sleep(1.5)
        np.testing.assert_allclose(app.preview.solution.goal_camera_m, released)   # dead-man
        assert app.thread.latest().record.mode is Mode.RUNNING
        page.screenshot(path=str(ARTIFACTS / "10_following.png"))

        page.get_by_role("button", name="Stop").click()
        assert wait_for(lambda: app.thread.latest().record.mode is Mode.HOLDING, 30)
        held = app.devices.actuator.accepted().copy()
        time.sleep(1.0)
        np.testing.assert_array_equal(app.devices.actuator.accepted(), held)
