"""The operator app in a real browser (headless Chromium): click the camera image, see the preview,
Start, see the error fall and "settled", Stop, see the robot hold. Screenshots go to
test-artifacts/browser/."""

import contextlib
import time

import numpy as np

from app.config import load_config
from app.control.loop import Mode
from app.ui.operator_app import WORLD_T_BASE, OperatorApp
from core.camera_model import transform_points
from tests.app.ui.browser import (
    ARTIFACTS,
    PAGE_MS,
    H,
    W,
    browser_page,
    click_pixel,
    take_control,
    wait_until_streaming,
)
from tests.app.waiting import wait_for


@contextlib.contextmanager
def app_in_browser():
    """(app, page): the app on a free port, open in headless Chromium, its image streaming."""
    app = OperatorApp(load_config(None), port=0)
    try:
        with browser_page(app.url, W, H) as page:
            wait_until_streaming(page, app)
            take_control(page, app)
            yield app, page
    finally:
        app.close()




def test_click_preview_start_settle_stop_then_a_two_waypoint_task_by_clicking():
    """The first goal by a click (preview, Start, settled, Stop, held); then, from the hold, a
    task of two waypoints built by clicking, run to its end (one app and browser for both)."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    with app_in_browser() as (app, page):
        time.sleep(1.0)                    # let the browser draw what streamed
        page.screenshot(path=str(ARTIFACTS / "01_loaded.png"))

        click_pixel(page, app, 700, 430)
        assert app.preview is not None and app.preview.solution.reachable
        u, v = app.preview.goal_pixel
        assert abs(u - 700) < 15 and abs(v - 430) < 15     # the click landed on that pixel
        time.sleep(0.5)
        page.screenshot(path=str(ARTIFACTS / "02_preview.png"))
        assert app.thread.latest().record.mode is Mode.IDLE   # a preview moves nothing

        # The ghost's tip and the goal marker now lie on that pixel, in front of the image:
        # a click there still reaches the image (the scene's meshes do not catch clicks).
        click_pixel(page, app, 700, 430)

        page.get_by_role("button", name="Start").click()
        assert wait_for(lambda: app.thread.latest().record.mode is Mode.RUNNING, 30)
        page.get_by_text("settled").first.wait_for(timeout=PAGE_MS)
        page.screenshot(path=str(ARTIFACTS / "03_settled.png"))
        rec = app.thread.latest().record
        err = np.linalg.norm(rec.features[:, :2] - rec.reference[:, :2], axis=1)
        assert np.all(err < app.cfg.controller.settle_threshold_px)

        page.get_by_role("button", name="Stop").click()
        assert wait_for(lambda: app.thread.latest().record.mode is Mode.HOLDING, 30)
        page.get_by_text("holding").first.wait_for(timeout=PAGE_MS)
        held = app.devices.actuator.accepted().copy()
        time.sleep(1.0)
        np.testing.assert_array_equal(app.devices.actuator.accepted(), held)
        page.screenshot(path=str(ARTIFACTS / "04_holding.png"))

        # From the hold: a task of two clicked waypoints.
        for u, v in [(700, 430), (600, 400)]:
            click_pixel(page, app, u, v)
            page.get_by_role("button", name="Add waypoint").click()
        assert wait_for(lambda: len(app.task_panel.steps) == 2, 30)
        page.get_by_text("waypoint 2").first.wait_for(timeout=PAGE_MS)
        page.get_by_role("button", name="Run task").click()
        page.get_by_text("task running").first.wait_for(timeout=PAGE_MS)
        page.screenshot(path=str(ARTIFACTS / "05_task_running.png"))
        page.get_by_text("task finished").first.wait_for(timeout=90_000)
        page.screenshot(path=str(ARTIFACTS / "06_task_finished.png"))
        seq = app.task_panel.sequencer
        assert seq.index == 2 and len(seq.errors_px) == 2
        assert all(e < 2 * app.cfg.controller.settle_threshold_px * app.model.sections
                   for e in seq.errors_px)


def test_click_outside_the_image_or_unreachable_moves_nothing():
    app = OperatorApp(load_config(None), port=0)
    try:
        # Straight through the solver path, as a click would: a pixel at the top edge in plane
        # mode lies above the base (unreachable); the reason is shown and nothing is queued.
        p = app.preview_pixel((640.0, 2.0))
        assert not p.solution.reachable and p.solution.reason
        assert app.preview is None
        assert "Goal refused" in app.goal.preview_md.content
        app.start()
        assert "Set a goal first" in app.goal.preview_md.content
        time.sleep(0.5)
        assert app.thread.latest().record.mode is Mode.IDLE
    finally:
        app.close()


def test_gizmo_sets_a_3d_goal_and_with_follow_on_the_robot_follows_it_and_the_jog():
    """The gizmo on request, its goal's preview; then Follow (app.ui.follow_mode): Start once,
    the gizmo moved step by step and the reference following each step while the robot keeps
    running; Jog +X held, the goal moving while it is held and not after; Stop holding at once.

    The gizmo's drag is played server-side (its position set and its update handler called, as
    a drag's messages do): a pointer drag of a WebGL handle at Chromium's software frame rate
    here (about one a second) would test the renderer, not the app. The jog is a real press and
    release of the button: viser's hold messages come from the page."""
    with app_in_browser() as (app, page):
        assert not app.scene.goal_gizmo.visible          # out of the camera image until asked for
        page.get_by_text("Drag a 3-D goal").click()
        assert wait_for(lambda: app.scene.goal_gizmo.visible, 30)
        # Where a drag would leave it: 0.2 m below the base, 0.1 m to the side (base frame).
        base_goal = np.array([0.10, 0.0, 0.20])
        app.scene.goal_gizmo.position = tuple(transform_points(WORLD_T_BASE, base_goal))
        app.goal.on_gizmo(None)
        page.get_by_text("Preview ready").wait_for(timeout=PAGE_MS)
        # The solved shape's end effector is at the goal.
        tip_cam = app.preview.solution.tips_camera_m[-1]
        tip_base = transform_points(app.model.base_T_cam, tip_cam)
        np.testing.assert_allclose(tip_base, base_goal, atol=1e-3)

        page.get_by_text("Follow", exact=True).click()
        assert wait_for(lambda: app.runtime.follow.enabled, 30)
        page.get_by_role("button", name="Start").click()
        assert wait_for(lambda: app.thread.latest().record.mode is Mode.RUNNING, 30)
        # A drag: 10 steps of 3 mm along the camera's x, 0.2 s apart.
        start = np.asarray(app.preview.solution.goal_camera_m, float)
        references = []
        for k in range(1, 11):
            goal = start + np.array([0.003 * k, 0.0, 0.0])
            app.scene.goal_gizmo.position = tuple(transform_points(app.scene.world_T_cam, goal))
            app.goal.on_gizmo(None)
            time.sleep(0.2)
            rec = app.thread.latest().record
            assert rec.mode is Mode.RUNNING              # no stop, no Start between the goals
            references.append(rec.reference.copy())
        moves = [np.max(np.abs(b - a)) for a, b in zip(references, references[1:], strict=False)]
        assert sum(m > 0 for m in moves) >= 6            # the reference moved with the drag
        assert app.goal.preview_md.content.startswith("**Following**")
        dragged = np.asarray(app.preview.solution.goal_camera_m, float)
        np.testing.assert_allclose(dragged, start + [0.03, 0.0, 0.0], atol=1e-6)

        # Jog +X (10 mm/s) held, then released.
        page.get_by_text("Jog", exact=True).click()
        button = page.get_by_role("button", name="Jog +X")
        button.wait_for(timeout=PAGE_MS)
        button.hover()
        page.mouse.down()
        assert wait_for(lambda: app.preview.solution.goal_camera_m[0] > dragged[0] + 0.004, 30)
        page.mouse.up()
        time.sleep(1.0)                                 # messages in flight land
        released = np.asarray(app.preview.solution.goal_camera_m, float)
        time.sleep(1.0)
        np.testing.assert_allclose(app.preview.solution.goal_camera_m, released)   # dead-man
        assert app.thread.latest().record.mode is Mode.RUNNING
        page.screenshot(path=str(ARTIFACTS / "10_following.png"))

        page.get_by_role("button", name="Stop").click()
        assert wait_for(lambda: app.thread.latest().record.mode is Mode.HOLDING, 30)
        held = app.devices.actuator.accepted().copy()
        time.sleep(0.5)
        np.testing.assert_array_equal(app.devices.actuator.accepted(), held)
