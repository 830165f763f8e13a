"""The operator app in a real browser on hardware drivers: a replay camera (looping) and the
Dynamixel servos emulated on a pty. No simulation panel; the device health is shown; Start and
Stop reach the servos."""

import time

from app.config import load_config
from app.control.loop import Mode
from app.control.realtime import threads_started_here_realtime
from app.ui.operator_app import OperatorApp
from drivers.dynamixel.emulator import Bench, DynamixelEmulator
from tests.app.devices.hardware_setup import (
    FLAT,
    ZERO,
    hardware_config,
)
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


def goal_count(emu) -> int:
    return sum(len(g) for g in emu.all_goals().values())


def test_app_on_replay_and_emulated_servos(tmp_path, hardware_recording):
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    # The emulator stands for servos outside this PC: its thread (only it) starts real-time, so
    # that a loaded machine does not make the "servos" slow to answer.
    # A bench without return delays or latency timer: this test is of the app on hardware
    # devices, not of bus timing, and the emulator shares the GIL with the app and the browser.
    emu = DynamixelEmulator(FLAT, positions=dict.fromkeys(FLAT, ZERO),
                            bench=Bench(return_delay_us=0, latency_timer_ms=0.0))
    with threads_started_here_realtime(1):
        emu.__enter__()
    try:
        cfg = load_config(hardware_config(tmp_path, hardware_recording, emu.port, repeat=True))
        app = OperatorApp(cfg, port=0)
        try:
            assert not app.devices.simulated
            with browser_page(app.url, W, H) as page:
                wait_until_streaming(page, app)
                take_control(page, app)
                page.get_by_text("bus errors").first.wait_for(timeout=PAGE_MS)
                page.get_by_text("camera fps").first.wait_for(timeout=PAGE_MS)
                assert page.get_by_text("Simulation", exact=True).count() == 0
                assert page.get_by_text("Reset to retracted").count() == 0

                click_pixel(page, app, 340, 190)
                idle_goals = goal_count(emu)
                page.get_by_role("button", name="Start").click()
                assert wait_for(lambda: app.thread.latest().record.mode is Mode.RUNNING, 30)
                assert wait_for(lambda: goal_count(emu) >= idle_goals + 5 * len(FLAT), 30)
                page.get_by_text("tracking error").first.wait_for(timeout=PAGE_MS)
                page.screenshot(path=str(ARTIFACTS / "hw_01_running.png"))

                page.get_by_role("button", name="Stop").click()
                # The replayed images do not follow the servos, so the loop may have faulted
                # first (the stall watch): the fault's reason then stays, with the Stop noted.
                assert wait_for(lambda: app.thread.latest().record.mode is Mode.HOLDING or (
                    app.thread.latest().record.mode is Mode.FAULT and "(then stopped by the "
                    "operator)" in app.thread.latest().record.message), 30), \
                    app.thread.latest().record.message
                time.sleep(0.3)            # the hold itself sets each goal once more
                held = emu.all_goals()
                time.sleep(1.0)
                assert emu.all_goals() == held          # nothing moves after the hold
                page.get_by_text("holding" if app.thread.latest().record.mode is Mode.HOLDING
                                 else "fault").first.wait_for(timeout=PAGE_MS)
                page.screenshot(path=str(ARTIFACTS / "hw_02_holding.png"))

                # A servo overloads (its torque off, latched): the status names it, and
                # Recover (only while the robot holds) reboots it and restores its turn.
                emu.servo(4).inject_hardware_error(0x20)
                page.get_by_text("hardware error: overload").first.wait_for(timeout=PAGE_MS)
                page.get_by_text("Recover first").first.wait_for(timeout=PAGE_MS)
                said = []
                app.thread.add_listener(lambda rec: said.append(rec.message or ""))
                page.get_by_role("button", name="Recover").click()
                # The replayed images do not follow the servos: the camera's check of the turns
                # may take the status's place soon after, so the loop's own account is read.
                assert wait_for(lambda: any(m.startswith("Recovered: servo 4 (section 2, "
                                                         "tendon 1) rebooted (overload")
                                            for m in said), 30), said[-3:]
                assert emu.servo(4).table[70] == 0 and emu.servo(4).table[64] == 1
                page.screenshot(path=str(ARTIFACTS / "hw_03_recovered.png"))
        finally:
            app.close()
    finally:
        emu.close()
