"""Benchmark: the app's control period at 30 Hz while a browser (headless Chromium) is connected
and the camera image streams, and the click-to-preview latency seen in the browser.

Target: control period p99 within 10 % of the nominal period with the image at >= 15 fps;
preview within 150 ms of the click, seen in the browser. The click is timed in the page (its
clock is the machine's): from Playwright sending it to the frame after the one that painted the
preview, split into reaching the page, the app's part and the browser's part; the browser's own
frame time is printed beside it, since every step in the browser waits on a frame.
Run: `make bench` (or `python tests/benchmarks/bench_app.py [--seconds S] [--split-cores]
[--realtime-priority N]`).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from app.config import load_config  # noqa: E402
from app.ui.operator_app import OperatorApp  # noqa: E402
from tests.app.ui.browser import browser_page, screen_point_of_pixel  # noqa: E402
from tests.benchmarks.machine_unit import Units, bare_detection_ms  # noqa: E402
from tests.benchmarks.result_files import RESULTS, read_result, result_header, write_result  # noqa: E402

# Timestamps (epoch ms) of the click reaching the page, the preview text entering the DOM, and the
# frame after the one that drew it (two animation frames later: that frame has been painted).
MARKS_JS = """() => {
  window.__marks = {};
  const now = () => performance.timeOrigin + performance.now();
  document.addEventListener("pointerdown", () => { window.__marks.down = now(); }, true);
  new MutationObserver(() => {
    const m = window.__marks;
    if (m.down === undefined || m.dom !== undefined) return;
    if (!document.body.innerText.includes("Preview ready")) return;
    m.dom = now();
    requestAnimationFrame(() => requestAnimationFrame(() => { m.shown = now(); }));
  }).observe(document.body, {subtree: true, childList: true, characterData: true});
}"""

# Animation-frame intervals over 3 s while the image streams (ms).
FRAME_TIMES_JS = """() => new Promise((done) => {
  const t = [];
  const tick = (ts) => { t.push(ts); if (ts - t[0] < 3000) requestAnimationFrame(tick);
                         else done(t.slice(1).map((v, i) => v - t[i])); };
  requestAnimationFrame(tick);
})"""


RENDERER_JS = """() => {
  const gl = document.createElement("canvas").getContext("webgl2");
  const info = gl && gl.getExtension("WEBGL_debug_renderer_info");
  return info ? gl.getParameter(info.UNMASKED_RENDERER_WEBGL) : "unknown";
}"""


def pin_chromium(cores: set[int]) -> None:
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            if (proc / "comm").read_text().strip().startswith("chrom"):
                for task in (proc / "task").iterdir():
                    os.sched_setaffinity(int(task.name), cores)
        except OSError:
            continue


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--rate-hz", type=float, default=30.0)
    parser.add_argument("--viewport", nargs=2, type=int, default=(1600, 900), metavar=("W", "H"))
    parser.add_argument("--split-cores", action="store_true",
                        help="the app on core 0, Chromium on core 1 (here Chromium renders WebGL "
                             "in software and takes every core it can get; a lab PC renders on "
                             "its GPU)")
    parser.add_argument("--realtime-priority", type=int, default=None,
                        help="the control thread's SCHED_FIFO priority (app.realtime_priority; "
                             "0: normal scheduling)")
    args = parser.parse_args()
    bd_ms = bare_detection_ms()
    unit = Units(bd_ms)
    print(unit.header())
    cfg = load_config(None)
    cfg = dataclasses.replace(cfg, controller=dataclasses.replace(cfg.controller,
                                                                  rate_hz=args.rate_hz))
    if args.realtime_priority is not None:
        cfg = dataclasses.replace(cfg, app=dataclasses.replace(
            cfg.app, realtime_priority=args.realtime_priority))
    app = OperatorApp(cfg, port=0)
    try:
        w, h = args.viewport
        with browser_page(app.url, w, h) as page:
            page.get_by_text("mode:").first.wait_for(timeout=30_000)
            page.get_by_role("button", name="Take control").click()
            page.get_by_text("operator: client").first.wait_for(timeout=30_000)
            renderer = page.evaluate(RENDERER_JS)
            if args.split_cores:
                for task in Path("/proc/self/task").iterdir():   # every thread of the app
                    os.sched_setaffinity(int(task.name), {0})
                pin_chromium({1})
            time.sleep(3.0)
            scheduling = app.thread.wait_scheduled()
            # The browser's own frame time, which every step in the browser waits on.
            frame_ms = page.evaluate(FRAME_TIMES_JS)
            # Click-to-preview, timed in the page: the page's clock is the machine's clock.
            page.evaluate(MARKS_JS)
            latencies, server_ms = [], []
            for u, v in [(700, 430), (600, 400), (660, 450), (720, 380), (580, 440),
                         (690, 410), (630, 460), (710, 440), (650, 390), (600, 430)]:
                app.goal.preview_md.content = "waiting for a click"
                page.get_by_text("waiting for a click").wait_for(timeout=10_000)
                page.evaluate("() => { window.__marks = {}; }")
                x, y = screen_point_of_pixel(u, v, app.model.intrinsics, w, h)
                t0_ms = time.time() * 1e3
                page.mouse.click(x, y)
                page.wait_for_function("() => window.__marks.shown !== undefined",
                                       timeout=10_000)
                marks = page.evaluate("window.__marks")
                latencies.append([marks["down"] - t0_ms, marks["dom"] - t0_ms,
                                  marks["shown"] - t0_ms])
                server_ms.append(app.goal.last_click_ms)
            # Servo at the nominal rate while the image streams to the connected browser.
            page.get_by_role("button", name="Start").click()
            cycles0, frames0 = app.thread.latest().cycles, app.frames_streamed
            t0 = time.monotonic()
            time.sleep(args.seconds)
            status = app.thread.latest()
            elapsed = time.monotonic() - t0
            n = status.cycles - cycles0
            periods = np.array(status.periods_ms[-n + 1:]) if n > 1 else np.zeros(1)
            fps = (app.frames_streamed - frames0) / elapsed
    finally:
        app.close()
    nominal = 1e3 / args.rate_hz
    p50, p99 = np.percentile(periods, 50), np.percentile(periods, 99)
    lat = np.array(latencies)
    where = ("app on core 0, Chromium on core 1" if args.split_cores
             else "app and Chromium sharing both cores")
    print(f"control loop at {args.rate_hz:g} Hz for {elapsed:.0f} s with a browser connected "
          f"({where}; control thread: {scheduling}):")
    print(f"  period p50 {unit(p50)}, p99 {unit(p99)} (nominal {unit(nominal)}; "
          f"p99 within 10 %: {'met' if p99 <= 1.1 * nominal else 'NOT met'}), "
          f"overruns {status.overruns}, achieved {status.achieved_rate_hz:.1f} Hz")
    print(f"  image stream {fps:.1f} fps sent to the browser "
          f"({'>= 15: met' if fps >= 15 else '< 15: NOT met'})")
    shown = lat[:, 2]
    print(f"click-to-preview ({len(lat)} clicks), shown in the browser: median "
          f"{unit(np.median(shown))}, max {unit(shown.max())} "
          f"(<= 150 ms: {'met' if shown.max() <= 150 else 'NOT met'})")
    print(f"  in the app (ray -> pixel -> solve -> scene): median {unit(np.median(server_ms))}, "
          f"max {unit(np.max(server_ms))}")
    print(f"  in the browser, medians after the click was sent: reaches the page "
          f"{unit(np.median(lat[:, 0]))}, preview in the page {unit(np.median(lat[:, 1]))}, "
          f"painted {unit(np.median(shown))}")
    print(f"  browser frame time while streaming: median {unit(np.median(frame_ms))} "
          f"({1e3 / np.median(frame_ms):.0f} frames/s drawn), p90 "
          f"{unit(np.percentile(frame_ms, 90))} (viewport {w}x{h}; WebGL renderer: {renderer})")
    variant = ("split_cores" if args.split_cores else "shared_cores") + (
        "" if args.realtime_priority is None else f"_priority_{args.realtime_priority}")
    old = read_result("app") if (RESULTS / "app.json").exists() else {"variants": {}}
    old["variants"][variant] = {
        "rate_hz": args.rate_hz, "seconds": elapsed, "scheduling": str(scheduling),
        "period_p50_ms": float(p50), "period_p99_ms": float(p99), "overruns": status.overruns,
        "achieved_hz": status.achieved_rate_hz, "stream_fps": fps,
        "click_shown_median_ms": float(np.median(shown)), "click_shown_max_ms": float(shown.max()),
        "click_server_median_ms": float(np.median(server_ms)),
        "click_server_max_ms": float(np.max(server_ms)),
        "frame_median_ms": float(np.median(frame_ms)), "viewport": [w, h],
        "webgl_renderer": renderer, "bd_ms": bd_ms}
    path = write_result("app", {**result_header(bd_ms), "variants": old["variants"]})
    print(f"wrote {path.relative_to(ROOT)}")

if __name__ == "__main__":
    main()
