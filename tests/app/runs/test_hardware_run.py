"""`python -m app experiment` on hardware drivers: a replay camera (a recording made by the
SDK's recorder) and the Dynamixel bus emulated on a pty, on the wall clock."""

import json
import threading
import time

import numpy as np
import pytest

from app.cli.main import main
from drivers.dynamixel.emulator import DynamixelEmulator
from tests.app.devices.hardware_setup import (
    FLAT,
    TICKS_PER_M,
    ZERO,
    hardware_config,
)
from tests.app.runs.conftest import read_run_mcap

REFERENCE = """
[reference]
arcs = [{length_m = 0.14, curvature_per_m = 4.0, direction_deg = 30.0},
        {length_m = 0.12, curvature_per_m = 3.0, direction_deg = 200.0}]
"""


@pytest.fixture(scope="module")
def recording(hardware_recording):
    return hardware_recording


def scenario(tmp_path, recording, port, duration_s=3.0):
    return hardware_config(tmp_path, recording, port,
                           REFERENCE + f"[run]\nduration_s = {duration_s}\n")


def goal_lengths(emulator):
    """Each servo's goals as (time_s, tendon length m): the issue's tick formula inverted."""
    return {i: [(t, 0.08 - (g - ZERO) / TICKS_PER_M) for t, g in goals]
            for i, goals in emulator.all_goals().items()}


def test_replay_and_emulated_bus_run_to_the_end_inside_the_limits(tmp_path, recording):
    with DynamixelEmulator(FLAT, positions=dict.fromkeys(FLAT, ZERO)) as emu:
        path = scenario(tmp_path, recording, emu.port, duration_s=3.0)
        assert main(["experiment", str(path), "--out", str(tmp_path / "out")]) == 0
        goals = goal_lengths(emu)
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["truth"] is None and metrics["cycles"] >= 25
    assert "fault" not in metrics
    log = (tmp_path / "out" / "log.csv").read_text().splitlines()
    assert len(log) == metrics["cycles"] + 1
    speed = 0.02
    for servo, series in goals.items():
        times = np.array([t for t, _ in series])
        lengths = np.array([g for _, g in series])
        assert len(series) > 20, servo
        assert np.all(lengths >= 0.08 - 1e-5) and np.all(lengths <= 0.20 + 1e-5)
        # Within the speed limit per second of wall time (one period's lookback allowed, and a
        # tick of rounding).
        for t in times:
            window = (times > t - 1.0) & (times <= t)
            travel = np.sum(np.abs(np.diff(lengths[window])))
            assert travel <= speed * (1.0 + 0.1) + 2 / TICKS_PER_M, (servo, t, travel)


def run_with_fault(tmp_path, recording, inject, after_s=1.5):
    """Run the experiment on the emulated bus; inject(emulator) after after_s. Returns the exit
    status, the injection time, the end time and the goals."""
    result = {}
    with DynamixelEmulator(FLAT, positions=dict.fromkeys(FLAT, ZERO)) as emu:
        path = scenario(tmp_path, recording, emu.port, duration_s=3.5)

        def injector():
            time.sleep(after_s)
            result["injected"] = time.monotonic()
            inject(emu)

        thread = threading.Thread(target=injector, daemon=True)
        thread.start()
        result["status"] = main(["experiment", str(path), "--out", str(tmp_path / "out")])
        result["ended"] = time.monotonic()
        thread.join()
        result["goals"] = emu.all_goals()
        time.sleep(0.3)                   # the servos settle on their last goals
        result["present"] = {i: emu.present(i) for i in FLAT}
    return result


def test_hardware_error_mid_run_ends_it_within_a_second_with_only_the_hold(tmp_path,
                                                                           recording, capsys):
    r = run_with_fault(tmp_path, recording, lambda emu: emu.servo(5).inject_hardware_error())
    assert r["status"] == 1
    assert r["ended"] - r["injected"] < 1.0
    err = capsys.readouterr().err
    assert "servo 5 (section 2, tendon 2): hardware error: overload" in err
    changes_after = {i: [g for t, g in goals if t > r["injected"]]
                     for i, goals in r["goals"].items()}
    # At most the command in flight, the loop's hold and the hold at close; the holds set every
    # goal where the servo stands, so nothing moves more than a period's travel (2 mm) plus
    # the servo's lag behind its goal.
    for servo, changes in changes_after.items():
        assert len(changes) <= 3, (servo, changes)
        assert np.ptp(changes) / TICKS_PER_M < 0.004, (servo, changes)
    # The last goal of every servo is where it stands: a hold, not a step.
    for servo, goals in r["goals"].items():
        assert abs(goals[-1][1] - r["present"][servo]) <= 10, (servo, goals[-1], r["present"])
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert "hardware error" in metrics["fault"]
    # run.mcap, on the wall clock: the fault is in /events as an error, and every cycle that
    # log.csv has is in /servo.
    run = read_run_mcap(tmp_path / "out" / "run.mcap")
    faults = [m.message for _, _, m in run["/events"] if m.level == 4]      # Log.ERROR
    assert faults and "hardware error: overload" in faults[0]
    rows = (tmp_path / "out" / "log.csv").read_text().splitlines()[1:]
    assert len(run["/servo"]) == len(rows) and run["/servo"][-1][2]["mode"] == "fault"
    assert abs(run["/servo"][0][0] / 1e9 - time.time()) < 120        # Unix time


def test_bus_that_stops_answering_ends_the_run_within_one_and_a_half_seconds(tmp_path,
                                                                              recording, capsys):
    def silence(emu):
        emu.bus_silent = True

    r = run_with_fault(tmp_path, recording, silence)
    assert r["status"] == 1
    # A silent bus costs every read its timeout, the line's drain and its retry (~85 ms behind
    # the 16 ms latency timer assumed for a pty): three cycles' reads, the fault's hold and the
    # hold at close, about 0.5 s, then the outputs are written: 0.86-0.95 s on an idle machine
    # (before this session's changes too), 1.09 s once beside the rest of the suite.
    with capsys.disabled():
        print(f"silent bus: the run ended {r['ended'] - r['injected']:.2f} s after")
    assert r["ended"] - r["injected"] < 1.5
    assert "no reply" in capsys.readouterr().err
    changes_after = [g for goals in r["goals"].values() for t, g in goals if t > r["injected"]]
    assert changes_after == []            # a silent bus takes no goal at all


def test_missing_servo_at_start_exits_1_naming_it(tmp_path, recording, capsys):
    with DynamixelEmulator([1, 2, 3, 4, 5], positions=dict.fromkeys(FLAT, ZERO)) as emu:
        path = scenario(tmp_path, recording, emu.port)
        assert main(["experiment", str(path), "--out", str(tmp_path / "out")]) == 1
    assert "servo 6 (section 2, tendon 3) does not answer" in capsys.readouterr().err


def test_intrinsics_mismatch_is_refused_at_start(tmp_path, recording, capsys):
    with DynamixelEmulator(FLAT, positions=dict.fromkeys(FLAT, ZERO)) as emu:
        path = scenario(tmp_path, recording, emu.port)
        path.write_text(path.read_text().replace("fx = 455.0", "fx = 470.0"))
        assert main(["experiment", str(path), "--out", str(tmp_path / "out")]) == 2
    assert "camera.fx" in capsys.readouterr().err


TASK = """
[devices.gripper]
type = "dynamixel"
id = 7
open_position = 2048
closed_position = 1024

[[waypoint]]
name = "where the robot stands"
tendon_lengths_m = [[0.10, 0.09, 0.095], [0.09, 0.10, 0.095]]
threshold_px = 80.0
threshold_mm = 80.0
timeout_s = 5.0
action = "close"
wait_s = 0.3

[[waypoint]]
name = "let go"
tendon_lengths_m = [[0.10, 0.09, 0.095], [0.09, 0.10, 0.095]]
threshold_px = {px}
threshold_mm = 80.0
timeout_s = 1.5
action = "open"
"""


@pytest.mark.parametrize("threshold_px, status", [(80.0, 0), (0.01, 1)])
def test_task_on_hardware_drivers_runs_the_gripper_on_the_bus(tmp_path, recording, capsys,
                                                               threshold_px, status):
    with DynamixelEmulator(FLAT + [7], positions=dict.fromkeys(FLAT + [7], ZERO)) as emu:
        path = hardware_config(tmp_path, recording, emu.port,
                               TASK.format(px=threshold_px), repeat=True)
        path.write_text('name = "grip on the replay"\n' + path.read_text())
        assert main(["task", str(path), "--out", str(tmp_path / "out")]) == status
        gripper_goals = [g for _, g in emu.all_goals()[7]]
    results = json.loads((tmp_path / "out" / "results.json").read_text())
    trial = results["trials_detail"][0]
    assert trial["world"] == {}                       # no simulated world to judge by
    if status == 0:
        assert trial["success"] and gripper_goals[-2:] == [1024, 2048]   # closed, then opened
    else:
        assert not trial["success"] and "timed out" in trial["reason"]
        assert gripper_goals[-1] == 1024               # closed at the first waypoint only
