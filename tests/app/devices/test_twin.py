"""The digital twin: the real Dynamixel driver through the real SDK on the emulated bench, whose
horns drive the simulated robot that the simulated camera renders. The loop closes on the wall
clock through rendered images, marker detection and the bus."""

import dataclasses
import json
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
from app.control.start_pose import move_to
from app.devices.factory import load_tendon_calibration, open_devices
from app.runs.experiment import run_experiment
from drivers.interfaces import DeviceError
from tests.app.devices.twin_setup import twin_config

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
    assert bus["replies missed"] == 0
    # The driver kept its turns beside the calibration, as the bench its horns.
    assert (tmp_path / "twin_tendons.turns.json").exists()


def test_the_default_reference_converges_on_a_slow_bench(tmp_path):
    # 57600 baud and an FTDI's default 16 ms latency timer: the bus timeouts follow.
    result, bench = run_on_twin(twin_config(tmp_path, baudrate=57600, latency_timer_ms=16.0),
                                tmp_path)
    assert_converged_without_fault(result, bench)
    print(f"slow bench: {result.metrics['devices']}")


def test_a_noisy_bench_converges_with_the_bus_errors_counted(tmp_path):
    # 2.5 times the line (1 garbled byte in 5,000, 1 lost reply in 500) to see errors
    # in a short run; `make bench-twin` runs the for 60 s.
    result, bench = run_on_twin(twin_config(tmp_path, garble_rate=1 / 2000, loss_rate=1 / 200),
                                tmp_path)
    assert_converged_without_fault(result, bench)
    print(f"noisy bench: {result.metrics['devices']}")
    assert result.metrics["devices"]["bus errors"] > 0


def test_a_second_start_finds_every_tendon_where_the_first_left_it(tmp_path):
    cfg = twin_config(tmp_path)
    model = model_from_config(cfg)
    target = np.array([[0.10, 0.16, 0.13], [0.18, 0.09, 0.12]])
    clock = WallClock()
    devices, _ = open_devices(cfg, model, clock.now)
    with devices:
        move_to(devices.actuator, target, cfg.controller.max_tendon_speed_mps, clock,
                1.0 / cfg.controller.rate_hz)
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


@pytest.mark.parametrize("CUT_S", [1.0, 0.05])   # the loop sees it; a brown-out between reads
def test_a_power_cut_mid_run_faults_and_the_next_start_knows_every_tendon_or_refuses(
        tmp_path, capsys, CUT_S):
    cfg = twin_config(tmp_path, duration_s=9.0, power_cut_at_s=7.0, power_cut_for_s=CUT_S)
    result, bench = run_on_twin(cfg, tmp_path)
    print(f"power cut: {result.fault}")
    assert result.fault is not None and "servo" in result.fault
    assert bench["violations_last_run"] == {}
    # Power is back: the servos report single turns. Each tendon is known within 1 mm, or the
    # start is refused naming the servos.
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
        k, j = np.argwhere(ids == row["id"])[0]
        assert (abs(row["length_mm"] - true_mm[k, j]) < 1.0
                or any(f"servo {row['id']}" in p for p in report["problems"])), row
    try:
        devices, _ = open_devices(cfg, model_from_config(cfg), WallClock().now)
    except DeviceError as exc:
        print(f"refused: {exc}")
        assert "servo" in str(exc) and "calibrate tendons" in str(exc)
        return
    with devices:
        truth = devices.twin.bench.lengths_m()
        assert np.abs(devices.actuator.accepted() - truth).max() < 1e-3
    assert json.loads((tmp_path / "twin_tendons.twin.json").read_text())[
        "violations_last_run"] == {}


def test_after_a_brown_out_start_sets_the_servos_up_again_from_the_saved_turns(tmp_path):
    cfg = twin_config(tmp_path)
    clock = WallClock()
    devices, _ = open_devices(cfg, model_from_config(cfg), clock.now)
    with devices:
        act, bench = devices.actuator, devices.twin.bench
        # 0.10 m is 2608 ticks from the straight robot's 2048: past the servos' first turn.
        move_to(act, np.full((2, 3), 0.10), cfg.controller.max_tendon_speed_mps, clock,
                1.0 / cfg.controller.rate_hz)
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
