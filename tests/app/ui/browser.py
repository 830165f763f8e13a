"""Headless Chromium for the browser tests and benchmarks (Debian's chromium, Playwright)."""

from __future__ import annotations

import contextlib
import os
import shutil

# How long a page may take to show what the app already did: on this 2-core machine with no GPU
# and two busy processes beside it, Chromium draws about one frame a second.
PAGE_MS = 60_000

CHROMIUM = os.environ.get("SHAPESERVO_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@contextlib.contextmanager
def browser_pages(url: str, count: int, width: int = 1600, height: int = 900):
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
                page = browser.new_context(viewport={"width": width, "height": height}).new_page()
                page.goto(url)
                pages.append(page)
            yield pages
        finally:
            browser.close()


@contextlib.contextmanager
def browser_page(url: str, width: int = 1600, height: int = 900):
    with browser_pages(url, 1, width, height) as (page,):
        yield page


def screen_point_of_pixel(u: float, v: float, intr, width: int, height: int):
    """Where pixel (u, v) of the camera image appears on screen in the app's initial view
    (the viewer at the camera's pose with its vertical field of view)."""
    fy_screen = height / 2 / (intr.height / 2 / intr.fy)
    return (width / 2 + (u - intr.cx) * fy_screen / intr.fy,
            height / 2 + (v - intr.cy) * fy_screen / intr.fy)
