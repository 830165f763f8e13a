"""Camera calibration in simulation (the true camera moved away from the configured one) and
tendon calibration on the emulated bus."""

import tomllib
from pathlib import Path

import numpy as np
import pytest

from app.cli.calibrate import calibration_poses
from app.cli.main import main
from app.config import apply_camera_calibration, load_config
from app.config.robot_model import model_from_config
from app.devices.sim import true_cam_T_base
from app.runs.experiment import run_experiment
from core.camera_calibration import pose_difference
from drivers.dynamixel.emulator import DynamixelEmulator

ROOT = Path(__file__).resolve().parents[3]
# Camera calibration in simulation runs on the simulated clock: those tests run beside the timed
# ones, at a low priority (tests/suite.py); the tendons' on the emulated bus are timed.
SIM_CLOCK = pytest.mark.sim_clock
POSE_ERROR = """
[sim]
camera_position_error_m = [0.0087, -0.0087, 0.0087]
camera_rotation_error_deg = [1.8, -1.8, 1.5]
"""


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cal")
    scenario = folder / "two.toml"
    scenario.write_text((ROOT / "static/scenarios/two_sections.toml").read_text() + POSE_ERROR)
    out = folder / "camera_cal.toml"
    assert main(["calibrate", "camera", "--config", str(scenario), "--out", str(out)]) == 0
    return scenario, out


@SIM_CLOCK
def test_calibration_recovers_the_true_camera_pose(calibrated):
    scenario, out = calibrated
    cfg = load_config(scenario, need_reference=True)
    model = model_from_config(cfg)
    truth = true_cam_T_base(cfg)
    before_m, before_deg = pose_difference(model.cam_T_base, truth)
    assert before_m > 0.0149 and before_deg > 2.9
    written = tomllib.loads(out.read_text())
    assert written["calibration"]["residual_px_rms"] < 1.0
    apply_camera_calibration(cfg, out)
    after_m, after_deg = pose_difference(model_from_config(cfg).cam_T_base, truth)
    assert after_m < 0.002 and after_deg < 0.5


@SIM_CLOCK
def test_the_calibration_leaves_run_mcap_with_every_frame_it_observed(calibrated):
    """run.mcap beside the calibration: 5 frames a pose, each with its image, markers and the
    commanded pose; /events names each pose once and ends with the fit's figures."""
    import cv2

    from app.runs.recorded_run import RecordedRun
    from tests.app.runs.conftest import read_run_mcap

    scenario, out = calibrated
    poses = calibration_poses(model_from_config(load_config(scenario, need_reference=True)))
    path = out.parent / "run.mcap"
    run = read_run_mcap(path)
    frames = 5 * len(poses)
    assert len(run["/servo"]) == len(run["/camera/color"]) == len(run["/markers"]) == frames
    times = [t for t, _, _ in run["/servo"]]
    assert times == sorted(times) and len(set(times)) == frames
    servo = [m for _, _, m in run["/servo"]]
    assert {m["mode"] for m in servo} == {"idle"}
    assert all(all(m["visible"]) for m in servo)                  # both markers, every frame
    for p in (0, len(poses) - 1):
        assert servo[5 * p]["message"] == f"calibration: pose {p + 1} of {len(poses)}"
        np.testing.assert_allclose(servo[5 * p]["estimated_lengths_m"], poses[p])
    events = [m.message for _, _, m in run["/events"]]
    assert [e for e in events if "calibration: pose" in e] == [
        f"idle: calibration: pose {p + 1} of {len(poses)}" for p in range(len(poses))]
    assert events[-2].startswith("fit over") and events[-1].startswith(f"wrote {out}")
    image = cv2.imdecode(np.frombuffer(run["/camera/color"][0][2].data, np.uint8),
                         cv2.IMREAD_COLOR)
    assert image.shape == (720, 1280, 3)
    with RecordedRun(path) as recorded:
        assert len(recorded.servo) == frames and recorded.cycle(frames - 1).jpeg is not None


@SIM_CLOCK
def test_experiment_with_the_calibration_reaches_the_usual_figures(calibrated, tmp_path):
    scenario, out = calibrated
    cfg = load_config(scenario, need_reference=True)
    cfg.run.duration_s = 15.0
    uncalibrated = run_experiment(cfg).metrics
    assert main(["experiment", str(scenario), "--calibration", str(out),
                 "--out", str(tmp_path / "run")]) == 0
    import json

    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert m["converged"]
    assert m["steady_state"]["task_px"] < 1.0 and m["steady_state"]["task_mm"] < 2.0
    assert m["truth"]["tip_error_mm"] < 1.5
    # Without it the image converges just as well, on a shape that is really elsewhere.
    assert uncalibrated["truth"]["tip_error_mm"] > 3 * m["truth"]["tip_error_mm"]


@SIM_CLOCK
def test_calibration_poses_are_inside_the_stops_and_in_view():
    for name in ("two_sections", "three_sections"):
        cfg = load_config(ROOT / f"static/robots/{name}.toml")
        model = model_from_config(cfg)
        poses = calibration_poses(model)
        assert len(poses) >= 8
        assert np.all(poses >= cfg.robot.length_min_m) and np.all(poses <= cfg.robot.length_max_m)
        for lengths in poses:
            assert np.all(model.intrinsics.contains(model.features_of_lengths(lengths)[:, :2]))


def test_tendon_calibration_records_the_zero_positions(tmp_path, capsys):
    ids = [1, 2, 3, 4, 5, 6]
    positions = {i: 1000 + 37 * i for i in ids}
    with DynamixelEmulator(ids, positions=positions) as emu:
        cfg = tmp_path / "robot.toml"
        cfg.write_text(f'[devices.camera]\ntype = "realsense"\n[devices.actuator]\n'
                       f'type = "dynamixel"\nport = "{emu.port}"\nbaudrate = 1000000\n')
        out = tmp_path / "tendons.toml"
        assert main(["calibrate", "tendons", "--config", str(cfg), "--out", str(out),
                     "--length-m", "0.09"]) == 0
    data = tomllib.loads(out.read_text())
    assert data == {"length_at_zero_m": 0.09,
                    "zero_ticks": [[1037, 1074, 1111], [1148, 1185, 1222]]}


@SIM_CLOCK
def test_tendon_calibration_refuses_the_simulated_actuator(capsys):
    assert main(["calibrate", "tendons", "--out", "/tmp/never.toml"]) == 2
    assert "devices.actuator.type" in capsys.readouterr().err


@SIM_CLOCK
def test_a_camera_that_drops_frames_still_calibrates(tmp_path):
    """A third of the frames dropped (seeded: the same drops every run): the calibration waits
    for the next frame, as the loop does, instead of giving up at the first one missing."""
    scenario = tmp_path / "lossy.toml"
    scenario.write_text((ROOT / "static/scenarios/two_sections.toml").read_text()
                        + POSE_ERROR + "camera_drop_rate = 0.3\n")
    out = tmp_path / "cam.toml"
    assert main(["calibrate", "camera", "--config", str(scenario), "--out", str(out)]) == 0
    assert tomllib.loads(out.read_text())["calibration"]["residual_px_rms"] < 1.0


@SIM_CLOCK
def test_a_tapered_four_tendon_robot_routed_from_the_base_calibrates(tmp_path):
    """Its poses are (P, N, 4) tendon lengths; the markers it sees are (P, N, 3) features."""
    scenario = tmp_path / "tapered.toml"
    scenario.write_text((ROOT / "static/scenarios/tapered_three_sections.toml").read_text()
                        + POSE_ERROR)
    out = tmp_path / "camera_cal.toml"
    assert main(["calibrate", "camera", "--config", str(scenario), "--out", str(out)]) == 0
    cfg = load_config(scenario, need_reference=True)
    truth = true_cam_T_base(cfg)
    apply_camera_calibration(cfg, out)
    after_m, after_deg = pose_difference(model_from_config(cfg).cam_T_base, truth)
    assert after_m < 0.002 and after_deg < 0.5
