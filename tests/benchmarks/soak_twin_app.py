"""Soak: the operator app on the digital twin, in headless Chromium, for N minutes of clicks,
Starts and Stops (`make soak-twin`; `python tests/benchmarks/soak_twin_app.py --minutes 10`).

Each round clicks a goal pixel (one of several over the robot's reach), waits for its preview,
presses Start, lets the robot servo for a few seconds (sometimes to settling), and presses Stop;
every few rounds a second browser tab opens and closes. The twin is a realistic bench (1 Mbps,
return delay 500 us, latency timer 1 ms, no noise), so every fault is the program's: the script
prints each round's outcome and, at the end, the rounds, the faults (must be 0), the goals the
bench saw beyond the physical stops (must be 0), and the bus errors; exits 1
if a rule is broken. Screenshots of the first round and the last go to test-artifacts/soak/.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
from playwright.sync_api import TimeoutError as PlaywrightTimeout  # noqa: E402

from app.config import load_config  # noqa: E402
from app.control.loop import Mode  # noqa: E402
from app.ui.operator_app import OperatorApp  # noqa: E402
from tests.app.ui.browser import (  # noqa: E402
    H,
    W,
    browser_pages,
    click_pixel,
    take_control,
    wait_until_streaming,
)
from tests.app.waiting import wait_for  # noqa: E402

TWIN = ROOT / "static/robots/twin_two_sections.toml"
# Pixels of the 1280 x 720 image left of the panel in the 1000 x 562 window (x < 760 is left of it).
GOALS_PX = [(700, 430), (620, 400), (660, 360), (680, 470), (600, 450), (730, 440)]
ARTIFACTS = ROOT / "test-artifacts" / "soak"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    args = parser.parse_args()
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    folder = Path(tempfile.mkdtemp(prefix="soak-twin-"))
    shutil.copy(TWIN.parent / "twin_tendons.toml", folder / "twin_tendons.toml")
    shutil.copy(TWIN, folder / "twin.toml")
    app = OperatorApp(load_config(folder / "twin.toml"), port=0)
    faults, rounds, no_preview = [], 0, 0
    rng = np.random.default_rng(0)

    def on_cycle(rec):
        if rec.mode is Mode.FAULT and (not faults or faults[-1] != rec.message):
            faults.append(rec.message)
            print(f"  fault: {rec.message}", flush=True)

    app.thread.add_listener(on_cycle)
    try:
        with browser_pages(app.url, 1) as (page,):
            wait_until_streaming(page, app)
            take_control(page, app)
            end = time.monotonic() + args.minutes * 60
            while time.monotonic() < end:
                rounds += 1
                u, v = GOALS_PX[rounds % len(GOALS_PX)]
                try:
                    click_pixel(page, app, u, v)
                except PlaywrightTimeout:
                    no_preview += 1
                    print(f"round {rounds}: no preview for ({u}, {v}): "
                          f"{app.goal.preview_md.content!r}", flush=True)
                    continue
                page.get_by_role("button", name="Start").click()
                wait_for(lambda: app.thread.latest().record.mode is not Mode.IDLE, 30)
                time.sleep(float(rng.uniform(2.0, 12.0)))
                mode = app.thread.latest().record.mode
                if rounds == 1:
                    page.screenshot(path=str(ARTIFACTS / "first_round.png"))
                page.get_by_role("button", name="Stop").click()
                wait_for(lambda: app.thread.latest().record.mode in (Mode.HOLDING, Mode.FAULT),
                         30)
                print(f"round {rounds}: goal ({u}, {v}), {mode.name.lower()} at Stop; "
                      f"{len(faults)} faults so far", flush=True)
                if rounds % 5 == 0:            # a second tab comes and goes, read-only
                    other = page.context.browser.new_context(
                        viewport={"width": W, "height": H}).new_page()
                    other.goto(app.url)
                    other.get_by_text("mode:").first.wait_for(timeout=60_000)
                    other.context.close()
            page.screenshot(path=str(ARTIFACTS / "last_round.png"))
        health = app.devices.health()
    finally:
        app.close()
    state = json.loads((folder / "twin_tendons.twin.json").read_text())
    violations = sum(len(v) for v in state["violations_last_run"].values())
    print(f"\n{rounds} rounds in {args.minutes:g} min ({no_preview} without a preview); "
          f"faults: {len(faults)}; goals past the "
          f"stops: {violations}; bus errors {health.get('bus errors')}, replies missed "
          f"{health.get('replies missed')}")
    for message in faults:
        print(f"  fault: {message}")
    return 1 if faults or violations else 0


if __name__ == "__main__":
    sys.exit(main())
