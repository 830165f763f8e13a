"""`review` in a real browser (headless Chromium): a recorded run that faulted, the slider moved,
the image and the error seen to change; the fault jumped to; no button that could drive a
device. Screenshots go to test-artifacts/browser/."""

import io

import numpy as np

from app.runs.recorded_run import RecordedRun
from app.ui.review_app import ReviewApp
from tests.app.runs.conftest import record_faulting_run
from tests.app.ui.browser import ARTIFACTS, PAGE_MS, browser_page
from tests.app.waiting import wait_for

# Every button of the operator app that commands the robot, a task, a recording or a file.
DEVICE_BUTTONS = ("Take control", "Start", "Stop", "Clear goal", "Run task", "Step", "Abort",
                  "Record", "Reset to retracted", "Add waypoint", "Move up", "Delete", "Save",
                  "Load")


def image_region(page) -> np.ndarray:
    """The page as the operator sees it, where the camera image is (left of the panel)."""
    import cv2

    png = page.screenshot()
    shot = cv2.imdecode(np.frombuffer(io.BytesIO(png).getvalue(), np.uint8), cv2.IMREAD_COLOR)
    return shot[60:500, 40:560].astype(float)


def status_text(page) -> str:
    """The state of the cycle shown (the markdown that starts with its time)."""
    return page.locator("p", has_text="(cycle ").first.inner_text()


def test_review_moves_through_a_recorded_run_and_drives_nothing(tmp_path):
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = tmp_path / "run.mcap"
    records = record_faulting_run(path)
    first_fault = next(i for i, r in enumerate(records) if r.mode.value == "fault")
    with RecordedRun(path) as run:
        app = ReviewApp(run, port=0)
        try:
            with browser_page(app.url) as page:
                page.get_by_text("review of").first.wait_for(timeout=PAGE_MS)
                assert wait_for(lambda: len(app.server.get_clients()) == 1, 30)
                page.wait_for_timeout(1500)             # let the first image draw
                start_text, start_image = status_text(page), image_region(page)
                page.screenshot(path=str(ARTIFACTS / "review_01_start.png"))
                assert "t = 0.00 s" in start_text and "error, end effector" in start_text

                # The slider, as a person moves it: press on its track, two thirds along
                # (into the servoing, before the camera is covered).
                track = page.get_by_role("slider").first.locator("xpath=..")
                box = track.bounding_box()
                page.mouse.click(box["x"] + box["width"] * 0.55, box["y"] + box["height"] / 2)
                assert wait_for(lambda: app.index not in (None, 0), 30)
                k = app.index
                assert wait_for(lambda: f"cycle {k + 1} of" in status_text(page), 30)
                page.wait_for_timeout(1500)
                moved_text, moved_image = status_text(page), image_region(page)
                page.screenshot(path=str(ARTIFACTS / "review_02_moved.png"))
                error = [line for line in moved_text.splitlines() if "end effector" in line]
                assert error and error[0] not in start_text     # the error changed
                assert np.abs(moved_image - start_image).mean() > 1.0   # the image too

                # Jump to the fault: the covered camera, the fault's reason on screen.
                page.get_by_role("button", name="Jump to the first fault").click()
                assert wait_for(lambda: app.index == first_fault, 30)
                assert wait_for(lambda: "lost for more than 1 s" in status_text(page), 30)
                page.wait_for_timeout(1500)
                fault_image = image_region(page)
                page.screenshot(path=str(ARTIFACTS / "review_03_fault.png"))
                assert np.abs(fault_image - moved_image).mean() > 1.0

                # Nothing to drive a device with: none of the operator app's buttons.
                for name in DEVICE_BUTTONS:
                    assert page.get_by_role("button", name=name, exact=True).count() == 0, name
        finally:
            app.close()
