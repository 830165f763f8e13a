"""Headless Chromium for the browser tests and benchmarks (Debian's chromium, Playwright)."""

from __future__ import annotations

import contextlib
import os
import shutil
from pathlib import Path

from tests.app.waiting import wait_for

# How long a page may take to show what the app already did: on this 2-core machine with no GPU
# and two busy processes beside it, Chromium draws about one frame a second.
PAGE_MS = 60_000

# The browser tests' window. Chromium draws WebGL in software here (SwiftShader, in its GPU
# process), and every input event waits for a frame: at 1600 x 900 a click took 7-28 s on this
# 2-core machine, at 1000 x 562 (0.39 of the pixels; the panel still leaves the robot in view)
# 3-7 s.
W, H = 1000, 562

CHROMIUM = os.environ.get("SHAPESERVO_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@contextlib.contextmanager
def browser_pages(url: str, count: int, width: int = W, height: int = H):
    """count pages of url in one headless Chromium, each its own browsing context (so each is
    a client of its own to the app)."""
    from playwright.sync_api import sync_playwright

    if not os.path.exists(CHROMIUM):
        raise RuntimeError(f"no Chromium at {CHROMIUM}: `make test` installs Debian's chromium "
                           "(apt-get install chromium)")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS, headless=True)
        try:
            pages = []
            for _ in range(count):
                context = browser.new_context(viewport={"width": width, "height": height})
                # Every action, not only the waits: the first click on a page still loading its
                # scene took 22 s, once over 30 s (playwright's default) beside the other tests.
                context.set_default_timeout(PAGE_MS)
                page = context.new_page()
                page.goto(url)
                pages.append(page)
            yield pages
        finally:
            browser.close()


@contextlib.contextmanager
def browser_page(url: str, width: int = W, height: int = H):
    with browser_pages(url, 1, width, height) as (page,):
        yield page


def screen_point_of_pixel(u: float, v: float, intr, width: int, height: int):
    """Where pixel (u, v) of the camera image appears on screen in the app's initial view
    (the viewer at the camera's pose with its vertical field of view)."""
    fy_screen = height / 2 / (intr.height / 2 / intr.fy)
    return (width / 2 + (u - intr.cx) * fy_screen / intr.fy,
            height / 2 + (v - intr.cy) * fy_screen / intr.fy)


def wait_until_streaming(page, app, clients: int = 1) -> None:
    """The panel is up, the client is connected and the camera image has streamed in."""
    page.get_by_text("mode:").first.wait_for(timeout=PAGE_MS)
    assert wait_for(lambda: len(app.server.get_clients()) == clients, 30)
    assert wait_for(lambda: app.frames_streamed >= 10, 30)




def take_control(page, app) -> None:
    """Press Take control; wait until this page's client operates."""
    before = app.runtime.operator
    page.get_by_role("button", name="Take control").click()
    assert wait_for(lambda: app.runtime.operator not in (None, before), 30)
    page.get_by_text(f"operator: client {app.runtime.operator}").first.wait_for(timeout=PAGE_MS)


def click_pixel(page, app, u: float, v: float) -> None:
    """Click where pixel (u, v) of the camera image is on screen; wait for its preview."""
    app.goal.preview_md.content = "waiting for a click"
    page.get_by_text("waiting for a click").wait_for(timeout=PAGE_MS)
    x, y = screen_point_of_pixel(u, v, app.model.intrinsics, W, H)
    page.mouse.click(x, y)
    page.get_by_text("Preview ready").wait_for(timeout=PAGE_MS)


ARTIFACTS = Path(__file__).resolve().parents[3] / "test-artifacts" / "browser"
