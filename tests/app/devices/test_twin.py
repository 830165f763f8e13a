"""The digital twin: the real Dynamixel driver through the real SDK on the emulated bench, whose
horns drive the simulated robot that the simulated camera renders. The loop closes on the wall
clock through rendered images, marker detection and the bus."""

import dataclasses
import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from app.cli.main import main
from app.config import ConfigError, loads_config, read_toml
from app.config.robot_model import model_from_config
from app.control.clock import WallClock
from app.control.scheduling import Scheduling, control_thread
from app.control.start_pose import move_to
from app.devices.factory import load_tendon_calibration, open_devices
from app.runs.experiment import run_experiment
from drivers.interfaces import DeviceError
from tests.app.devices.twin_setup import twin_config
from tests.app.runs.conftest import read_run_mcap

ROOT = Path(__file__).resolve().parents[3]


def run_on_twin(cfg, tmp_path):
    """run_experiment; and the bench's own record (the state it keeps between runs)."""
    result = run_experiment(cfg)
    return result, json.loads((tmp_path / "twin_tendons.twin.json").read_text())


def assert_converged_without_fault(result, bench):
    m = result.metrics
    assert m["converged"] and result.fault is None, (m, result.fault)
    assert m["steady_state"]["config_px"] < 5.0
    assert m["truth"]["tip_error_mm"] < 10.0          # the twin's robot is where the camera says
    assert bench["violations_last_run"] == {}         # no goal beyond the physical stops


def test_a_freeze_trips_the_watchdog_and_the_next_run_converges_on_a_realistic_bench(tmp_path):
    """A 1.5 s freeze of the whole program (SIGSTOP, SIGCONT) mid-run: the servos' watchdog
    trips, the run faults naming it; the next experiment runs normally."""
    twin_config(tmp_path)
    run = subprocess.Popen([sys.executable, "-m", "app", "experiment", str(tmp_path / "twin.toml"),
                            "--out", str(tmp_path / "frozen")], cwd=ROOT,
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    time.sleep(9.0)                      # started, ramped to the start pose, servoing
    run.send_signal(signal.SIGSTOP)
    time.sleep(1.5)
    run.send_signal(signal.SIGCONT)
    out, _ = run.communicate(timeout=120)
    assert run.returncode == 1, out
    # Named whichever the loop met first: the servos' own report, or the camera's stale frame
    # (captured before the freeze) with the hold's finding.
    assert "watchdog expired" in out and "servo 1 (section 1, tendon 1)" in out, out
    result, bench = run_on_twin(twin_config(tmp_path), tmp_path)
    assert_converged_without_fault(result, bench)
    bus = result.metrics["devices"]
    print(f"realistic bench: {bus}, cycle p99 {result.metrics['cycle_ms']['p99']:.1f} ms")
    # The freeze left nothing behind: the run converged, no fault. A reply the emulator sends
    # late is a missed one, as on a real bus; with the suite's other tests on both cores that
    # happened once in a 30 s run (1 in 3 suite runs; 0 when run alone), and the driver rides
    # it out (three in a row are a fault). More than one would be the freeze's doing.
    assert bus["replies missed"] <= 1, bus
    # The driver kept its turns beside the calibration, as the bench its horns.
    assert (tmp_path / "twin_tendons.turns.json").exists()


def test_the_default_reference_converges_on_a_slow_noisy_bench_with_the_bus_errors_counted(
        tmp_path):
    # 57600 baud and an FTDI's default 16 ms latency timer (the bus timeouts follow), on a line
    # at 2.5 times the noise (1 garbled byte in 5,000, 1 lost reply in 500) to see
    # errors in a short run; `make bench-twin` runs the for 60 s. One run for both: a
    # lost reply on the slow bench costs the most.
    result, bench = run_on_twin(twin_config(tmp_path, baudrate=57600, latency_timer_ms=16.0,
                                            garble_rate=1 / 2000, loss_rate=1 / 200), tmp_path)
    assert_converged_without_fault(result, bench)
    print(f"slow noisy bench: {result.metrics['devices']}")
    assert result.metrics["devices"]["bus errors"] > 0
    # A hardware run's control thread asks for the app's real-time priority, as the app's does
    # (granted or refused: the run says which).
    assert "priority 50" in result.metrics["control_thread"], result.metrics["control_thread"]


def test_a_second_start_finds_every_tendon_where_the_first_left_it(tmp_path):
    cfg = twin_config(tmp_path)
    model = model_from_config(cfg)
    target = np.array([[0.10, 0.16, 0.13], [0.18, 0.09, 0.12]])
    clock = WallClock()
    devices, _ = open_devices(cfg, model, clock.now)
    with devices:
        move_to(devices.actuator, target, cfg.controller.max_tendon_speed_mps, clock,
                1.0 / cfg.controller.rate_hz, scheduling=Scheduling.from_config(cfg))
        truth_first = devices.twin.bench.lengths_m()
    # The next run: the servos come up as after a power-on (single-turn readings); the driver
    # takes each to the turn its saved position says.
    devices, _ = open_devices(cfg, model, WallClock().now)
    with devices:
        truth = devices.twin.bench.lengths_m()
        np.testing.assert_allclose(truth, truth_first, atol=1e-4)
        np.testing.assert_allclose(devices.actuator.accepted(), truth, atol=1e-3)


def test_a_sim_camera_goes_only_with_the_sim_actuator_or_the_twin():
    with pytest.raises(ConfigError, match="devices.actuator.type"):
        loads_config('[devices.camera]\ntype = "sim"\n[devices.actuator]\ntype = "dynamixel"\n'
                     'port = "/dev/ttyUSB0"\n')
    with pytest.raises(ConfigError, match="devices.actuator.type"):
        loads_config('[devices.camera]\ntype = "realsense"\n[devices.actuator]\n'
                     'type = "dynamixel"\nport = "twin"\n')
    with pytest.raises(ConfigError, match="devices.twin.loss_rate"):
        loads_config('[devices.twin]\nloss_rate = 2\n')
    cfg = loads_config('[devices.actuator]\ntype = "dynamixel"\nport = "twin"\n')
    assert cfg.devices.is_twin and cfg.devices.sim_world and not cfg.devices.simulated


def assert_every_tendon_known_or_refused(cfg, tmp_path, capsys):
    """After a power cut, power back (the servos report single turns): `devices` and the next
    start know each tendon within 1 mm of the bench's truth, or refuse naming the servos."""
    cfg = dataclasses.replace(cfg, devices=dataclasses.replace(
        cfg.devices, twin=dataclasses.replace(cfg.devices.twin, power_cut_at_s=None)))
    # `devices` (its own process on a lab PC; here in this one) reads the same as connect.
    capsys.readouterr()
    assert main(["devices", "--config", str(tmp_path / "twin.toml"), "--json"]) in (0, 1)
    report = json.loads(capsys.readouterr().out)
    horns = json.loads((tmp_path / "twin_tendons.twin.json").read_text())["horn_ticks"]
    ids = np.array(cfg.devices.actuator.ids)
    true_mm = load_tendon_calibration(cfg).lengths(
        np.vectorize(lambda i: horns[str(i)])(ids)) * 1e3
    for row in report["servos"]:
        if row["role"] == "gripper":
            assert row["answers"], row
            continue
        k, j = np.argwhere(ids == row["id"])[0]
        assert (abs(row["length_mm"] - true_mm[k, j]) < 1.0
                or any(f"servo {row['id']}" in p for p in report["problems"])), row
    try:
        devices, _ = open_devices(cfg, model_from_config(cfg), WallClock().now)
    except DeviceError as exc:
        with capsys.disabled():
            print(f"refused: {exc}")
        assert "servo" in str(exc) and "calibrate tendons" in str(exc)
        return
    with devices:
        truth = devices.twin.bench.lengths_m()
        assert np.abs(devices.actuator.accepted() - truth).max() < 1e-3
    assert json.loads((tmp_path / "twin_tendons.twin.json").read_text())[
        "violations_last_run"] == {}


def test_a_brown_out_mid_run_faults_and_the_next_start_knows_every_tendon_or_refuses(
        tmp_path, capsys):
    """Power gone for 0.05 s, between two of the loop's reads."""
    cfg = twin_config(tmp_path, duration_s=9.0, power_cut_at_s=7.0, power_cut_for_s=0.05)
    result, bench = run_on_twin(cfg, tmp_path)
    with capsys.disabled():
        print(f"power cut: {result.fault}")
    assert result.fault is not None and "servo" in result.fault
    assert bench["violations_last_run"] == {}
    assert_every_tendon_known_or_refused(cfg, tmp_path, capsys)


def test_a_power_cut_mid_task_faults_the_task_and_the_next_start_knows_every_tendon(
        tmp_path, capsys):
    """`task --config` on the twin: the paper's cup stacking, cut to its first four waypoints
    (the gripper closes on the red cup at the second); the servos lose power for 1 s in the
    middle of it."""
    cfg = twin_config(tmp_path, power_cut_at_s=9.0, power_cut_for_s=1.0)
    text = (ROOT / "static/tasks/cup_stacking.toml").read_text()
    (tmp_path / "task.toml").write_text("[[waypoint]]".join(text.split("[[waypoint]]")[:5]))
    code = main(["task", str(tmp_path / "task.toml"), "--config", str(tmp_path / "twin.toml"),
                 "--out", str(tmp_path / "trial")])
    trial = json.loads((tmp_path / "trial/results.json").read_text())["trials_detail"][0]
    with capsys.disabled():
        print(f"power cut mid-task: exit {code}, {trial['reason']}")
    assert code == 1 and not trial["success"]
    assert trial["reason"].startswith("waypoint ") and "servo" in trial["reason"]
    # The trial's run.mcap has the fault, as an error, among its events.
    run = read_run_mcap(tmp_path / "trial" / "trial_0" / "run.mcap")
    assert any(m.level == 4 and "servo 1" in m.message for _, _, m in run["/events"])
    bench = json.loads((tmp_path / "twin_tendons.twin.json").read_text())
    assert bench["violations_last_run"] == {}
    assert_every_tendon_known_or_refused(cfg, tmp_path, capsys)


def test_after_a_brown_out_start_sets_the_servos_up_again_from_the_saved_turns(tmp_path):
    cfg = twin_config(tmp_path)
    clock = WallClock()
    devices, _ = open_devices(cfg, model_from_config(cfg), clock.now)
    with devices:
        act, bench = devices.actuator, devices.twin.bench
        # 0.10 m is 2608 ticks from the straight robot's 2048: past the servos' first turn.
        move_to(act, np.full((2, 3), 0.10), cfg.controller.max_tendon_speed_mps, clock,
                1.0 / cfg.controller.rate_hz, scheduling=Scheduling.from_config(cfg))
        assert np.all(bench.horn_ticks() > 4096)
        bench.emulator.cut_power()
        bench.emulator.restore_power()          # back within a cycle: torque off, turns lost
        with pytest.raises(DeviceError, match="restarted|jumped"):
            for _ in range(20):
                act.poll()
                time.sleep(0.05)
        act.resume()                            # the operator's Start
        assert act.restarted
        np.testing.assert_allclose(act.accepted(), bench.lengths_m(), atol=1e-3)
        for _ in range(10):                     # the bus kept alive: the watchdog is armed
            act.command(np.full((2, 3), 0.12))
            time.sleep(0.05)
        assert bench.emulator.violations == {}


def test_calibrate_camera_and_tendons_complete_on_the_twin_with_its_watchdog_on(tmp_path):
    from app.cli.calibrate import calibrate_camera_command, calibrate_tendons_command

    cfg = twin_config(tmp_path)
    # Twice the file's tendon speed between the poses (38 rpm on the 10 mm spools, inside the
    # XM430's 46): the moves are not what is tested, the settles are.
    cfg.controller.max_tendon_speed_mps = 0.04
    assert cfg.devices.actuator.watchdog_s < 0.6       # each settle outlasts the watchdog
    assert calibrate_camera_command(cfg, tmp_path / "cam.toml", settle_s=0.6,
                                    progress=lambda _m: None) == 0
    found = read_toml(tmp_path / "cam.toml")["camera"]
    np.testing.assert_allclose(found["base_position_m"], cfg.camera.base_position_m, atol=2e-3)
    # The tendons, with the robot straight at 0.14 m as the bench's spools have it: the
    # calibration the twin arrived with is found again.
    bench = json.loads((tmp_path / "twin_tendons.twin.json").read_text())
    bench["horn_ticks"] = dict.fromkeys(bench["horn_ticks"], 2048.0)
    (tmp_path / "twin_tendons.twin.json").write_text(json.dumps(bench))
    out = tmp_path / "recalibrated.toml"
    assert calibrate_tendons_command(cfg, out, 0.14, progress=lambda _m: None) == 0
    assert "zero_ticks = [[2048, 2048, 2048], [2048, 2048, 2048]]" in out.read_text()


def test_200_stops_at_random_phases_on_the_twin_leave_no_goal_written_after_the_hold(tmp_path):
    from tests.drivers.dynamixel.test_stop_latch import stop_at_random_phases

    cfg = twin_config(tmp_path)
    devices, _ = open_devices(cfg, model_from_config(cfg), WallClock().now)
    with devices:
        late_writes, sent, held = stop_at_random_phases(devices.actuator,
                                                        devices.twin.bench.emulator)
    print(f"twin: 200 Stops, {sent} commands sent between them, {held} refused as held, "
          f"{late_writes} goal writes after a hold")
    assert late_writes == 0 and held > 0 and sent > 200


def test_a_turn_that_contradicts_the_camera_is_refused_before_anything_moves(tmp_path, capsys):
    """The saved turns unwrap cleanly to the wrong turn (a whole turn off: another robot's
    file, or a horn turned a whole turn by hand): the camera's estimate catches it."""
    from app.control.loop import ControlLoop, LoopSettings, Mode

    cfg = twin_config(tmp_path)
    clock, period = WallClock(), 1.0 / cfg.controller.rate_hz
    devices, model = open_devices(cfg, model_from_config(cfg), clock.now)
    with devices:
        # Servo 1's tendon at 0.10 m: a turn (62.8 mm) longer still lies inside the stops.
        move_to(devices.actuator, np.array([[0.10, 0.12, 0.12], [0.14, 0.14, 0.14]]),
                cfg.controller.max_tendon_speed_mps, clock, period,
                scheduling=Scheduling.from_config(cfg))
    turns_file = tmp_path / "twin_tendons.turns.json"
    saved = json.loads(turns_file.read_text())
    cal = load_tendon_calibration(cfg)
    longer = cal.lengths(np.full((2, 3), 4096)) > cal.lengths(np.zeros((2, 3)))
    saved["positions"]["1"] += 4096 if longer[0, 0] else -4096      # a turn longer
    turns_file.write_text(json.dumps(saved))
    state = tmp_path / "twin_tendons.twin.json"
    horns = json.loads(state.read_text())["horn_ticks"]

    capsys.readouterr()
    assert main(["experiment", str(tmp_path / "twin.toml"), "--out", str(tmp_path / "r")]) == 1
    err = capsys.readouterr().err
    print(err)
    assert "servo 1 (section 1, tendon 1) reads 16" in err and "calibrate tendons" in err
    assert "servo 2 " not in err
    after = json.loads(state.read_text())
    assert after["violations_last_run"] == {}
    assert max(abs(after["horn_ticks"][i] - horns[i]) for i in horns) < 20   # nothing moved

    # The app's Start: the problem on screen while idle, and Start refused.
    devices, model = open_devices(cfg, model_from_config(cfg), clock.now)
    with devices:
        loop = ControlLoop(model, devices.camera, devices.actuator, clock,
                           LoopSettings.from_config(cfg))
        thread = control_thread(loop, Scheduling.from_config(cfg), devices.world_step)
        thread.run(cycles=3)
        assert "servo 1 (section 1, tendon 1) reads" in (loop.message or ""), loop.message
        loop.submit("set_reference", model.features_of_lengths(np.full((2, 3), 0.14)))
        loop.submit("start")
        thread.run(cycles=3)
        assert loop.mode is Mode.IDLE and loop.message.startswith("Start refused: servo 1")
    assert json.loads(state.read_text())["violations_last_run"] == {}


TWIN_TAPERED = ROOT / "static/robots/twin_tapered_three_sections.toml"


def test_a_tapered_robot_with_twelve_servos_at_its_base_converges_on_the_twin(tmp_path):
    """Four tendons a section routed from the base, each servo's own zero length (the file's
    lengths_at_zero_m) and stops (the sums of the sections' ranges along its path)."""
    cfg = twin_config(tmp_path, twin=TWIN_TAPERED)
    spools = load_tendon_calibration(cfg)
    np.testing.assert_allclose(spools.length_at_zero_m[:, 0], [0.125, 0.235, 0.33])
    result = run_experiment(cfg)
    assert_converged_without_fault(
        result, json.loads((tmp_path / "twin_tapered_tendons.twin.json").read_text()))
    assert result.metrics["devices"]["replies missed"] == 0
    # The robot held straight with every section at its shortest: twelve zeros, one length a
    # spool (a distal tendon is as long as the sections it runs through).
    from app.cli.calibrate import calibrate_tendons_command

    out = tmp_path / "recalibrated.toml"
    assert calibrate_tendons_command(cfg, out, None, progress=lambda _m: None) == 0
    written = read_toml(out)
    np.testing.assert_allclose(np.array(written["lengths_at_zero_m"])[:, 0], [0.09, 0.17, 0.24])
    assert np.array(written["zero_ticks"]).shape == (3, 4) and "length_at_zero_m" not in written


@pytest.mark.parametrize("text, words", [
    ("length_at_zero_m = 0.1\n", None),
    ("length_at_zero_m = 0.13\n", "within every section's length range [0.09, 0.12] m"),
    ("length_at_zero_m = 0.1\nlengths_at_zero_m = [[0.1, 0.1, 0.1, 0.1]]\n", "not both"),
    ("lengths_at_zero_m = [[0.1, 0.1, 0.1, 0.1]]\n", "needs 3 lists of 4 lengths"),
])
def test_a_tendons_file_gives_one_length_for_the_straight_robot_or_one_a_spool(tmp_path, text,
                                                                               words):
    cfg = twin_config(tmp_path, twin=TWIN_TAPERED)
    ticks = "zero_ticks = [[2048, 2048, 2048, 2048], [2048, 2048, 2048, 2048], " \
            "[2048, 2048, 2048, 2048]]\n"
    (tmp_path / "twin_tapered_tendons.toml").write_text(text + ticks)
    if words is None:       # every section straight at 0.1 m: each tendon the sum to its tip
        np.testing.assert_allclose(load_tendon_calibration(cfg).length_at_zero_m,
                                   np.repeat([[0.1], [0.2], [0.3]], 4, axis=1))
    else:
        with pytest.raises(ConfigError, match=re.escape(words)):
            load_tendon_calibration(cfg)
