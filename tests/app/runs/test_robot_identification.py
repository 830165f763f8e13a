"""`identify` on a recording with a known answer: a three-section robot routed from the base,
its tendon angles a few degrees off, its radii 5-10 % off, each tendon's zero off, tracked in
a frame of its own with 0.5 mm of noise; the recording written as a lab's CSV would be."""

import csv
import json

import numpy as np
import pytest

from app.cli.main import main
from app.config import load_config
from app.config.robot_model import model_from_config
from app.runs.robot_identification import lengths_at_zero_m
from core.identification import Kinematics, predict_tips
from tests.app.runs.conftest import identify_report, predicted_tips_m

pytestmark = pytest.mark.sim_clock

ROBOT = """[robot]
sections = 3
routing = "from_base"
tendon_radius_m = 0.015
length_min_m = 0.06
length_max_m = 0.12

[devices.actuator]
ids = [[1, 2, 3], [4, 5, 6], [7, 8, 9]]
"""
NOISE_M = 0.0005
TRUE = Kinematics(np.array([0.4, -0.3, 1.9]), np.array([0.12, 0.35, 0.8]),
                  np.deg2rad([2.0, -3.0, 4.0]), np.array([1.07, 0.93, 1.09]),
                  np.array([[1.5, -2.0, 0.5], [-1.0, 2.5, 1.0], [0.0, -1.5, 2.0]]) * 1e-3)


def write_recording(path, model, rows: int, seed: int, repeats: int = 0) -> np.ndarray:
    """rows random pulls (each section bent and shortened, as a lab's patterns do), `repeats`
    of them commanded twice more; returns the true tips (R, 3) m, noise-free."""
    rng = np.random.default_rng(seed)
    pulls = rng.uniform(0.0, 0.02, (rows, 3, 3))
    pulls = np.cumsum(pulls, axis=1)                  # a distal tendon runs through the rest
    pulls = np.concatenate([pulls, np.repeat(pulls[:repeats], 2, axis=0)])
    tips = predict_tips(TRUE, model.tendons, lengths_at_zero_m(model), pulls)
    measured = tips + rng.normal(0, NOISE_M, tips.shape)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow([f"servo_{i}_mm" for i in range(1, 10)] + ["tip_x", "tip_y", "tip_z",
                                                            "pattern_label"])
        for k, (d, tip) in enumerate(zip(pulls, measured, strict=True)):
            w.writerow([f"{v * 1e3:.4f}" for v in d.ravel()] + [f"{v * 1e3:.4f}" for v in tip]
                       + ["repeat" if k >= rows else "random"])
    return tips


def test_identify_recovers_the_angles_radii_and_zeros_and_predicts_held_out_tips(tmp_path,
                                                                               capsys):
    robot = tmp_path / "robot.toml"
    robot.write_text(ROBOT)
    model = model_from_config(load_config(robot))
    write_recording(tmp_path / "train.csv", model, 200, seed=1, repeats=20)
    truth = write_recording(tmp_path / "val.csv", model, 60, seed=2)
    report = identify_report(capsys, "--robot", robot, "--data", tmp_path / "train.csv",
                             "--val", tmp_path / "val.csv", "--out", tmp_path / "fitted.toml")
    p = report["parameters"]
    # The angles relative to the first section's (the gauge: the base pose holds a common turn).
    want = np.rad2deg(TRUE.angle_offsets_rad - TRUE.angle_offsets_rad[0])
    np.testing.assert_allclose(p["angle_offsets_deg"], want, atol=1.0)
    np.testing.assert_allclose(p["tendon_radius_m"], 0.015 * TRUE.radius_gains, rtol=0.03)
    # The zero offsets trade with the base pose along the robot's axis (a longer robot, a base
    # further back) on pulls of a few mm: each is as good as its standard error says.
    off = np.abs(np.array(p["zero_offsets_mm"]) - TRUE.zero_offsets_m * 1e3)
    assert np.all(off <= 3 * np.array(p["zero_offsets_se_mm"]) + 0.05), (off, p)
    # Held out: within 1.2 x the tracker's noise (a 3-D distance: sqrt(3) x 0.5 mm rms), the
    # floor the repeated commands measure.
    noise_rms_mm = np.sqrt(3) * NOISE_M * 1e3
    assert report["holdout"]["rms_mm"] <= 1.2 * noise_rms_mm, report["holdout"]
    assert report["floor_mm"] == pytest.approx(noise_rms_mm, rel=0.25)
    assert set(report["by_label"]) == {"random"}
    import cv2

    figure = cv2.imread(str(tmp_path / "fitted.toml.png"))     # predicted against measured
    assert figure is not None and figure.shape[1] > figure.shape[0] > 100
    # The fitted file is a robot file; --predict gives the model's tips from it alone.
    fitted = load_config(tmp_path / "fitted.toml")
    assert fitted.identified is not None and fitted.robot.routing == "from_base"
    predicted = predicted_tips_m(tmp_path / "fitted.toml", tmp_path / "val.csv",
                                 tmp_path / "pred.csv")
    errors = np.linalg.norm(predicted - truth, axis=1) * 1e3
    assert np.sqrt(np.mean(errors ** 2)) < 0.6, errors      # against the noise-free truth


def test_a_recording_that_cannot_be_fitted_is_refused_by_name(tmp_path, capsys):
    robot = tmp_path / "robot.toml"
    robot.write_text(ROBOT)
    model = model_from_config(load_config(robot))
    write_recording(tmp_path / "a.csv", model, 30, seed=3)
    text = (tmp_path / "a.csv").read_text()
    (tmp_path / "nocol.csv").write_text(text.replace("servo_9_mm", "servo_99_mm"))
    (tmp_path / "nan.csv").write_text(text.replace(text.splitlines()[3].split(",")[0], "nan",
                                                   1))
    (tmp_path / "few.csv").write_text("\n".join(text.splitlines()[:6]) + "\n")

    def run(name):
        capsys.readouterr()
        code = main(["identify", "--robot", str(robot), "--data", str(tmp_path / name),
                     "--out", str(tmp_path / "f.toml")])
        return code, capsys.readouterr().err

    code, err = run("nocol.csv")
    assert code == 2 and "servo_9_mm" in err and "s3_t3_mm" in err
    code, err = run("nan.csv")
    assert code == 2 and "nan.csv:4" in err and "not finite" in err
    code, err = run("missing.csv")
    assert code == 2 and "missing.csv: no such file" in err
    code, err = run("few.csv")
    assert code == 2 and "rows for" in err and "parameters" in err
    assert not (tmp_path / "f.toml").exists()


def test_identify_on_simulated_experiments_finds_the_plants_true_radius(tmp_path, capsys):
    """The simulated robot's tendon radius is the model's x (1 + [sim] tendon_radius_error),
    0.10 by default: identify on three experiments (where the motors were, the true tips)
    finds it, and nothing else off."""
    import dataclasses

    from app.runs.experiment import run_experiment
    from app.runs.paper_protocol import protocol_configs

    runs = []
    for i, cfg in enumerate(protocol_configs(2, 3, seed0=40)):
        cfg = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, duration_s=3.0))
        (tmp_path / f"r{i}").mkdir()
        run_experiment(cfg, mcap_path=tmp_path / f"r{i}" / "run.mcap")
        runs.append(str(tmp_path / f"r{i}"))
    robot = tmp_path / "robot.toml"
    robot.write_text("[robot]\nsections = 2\n")
    capsys.readouterr()
    assert main(["identify", "--robot", str(robot), "--data", *runs, "--out",
                 str(tmp_path / "fitted.toml"), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    p = report["parameters"]
    np.testing.assert_allclose(p["tendon_radius_m"], [0.022, 0.022], rtol=0.005)
    np.testing.assert_allclose(p["angle_offsets_deg"], [0.0, 0.0], atol=0.1)
    np.testing.assert_allclose(p["zero_offsets_mm"], np.zeros((2, 3)), atol=0.1)
    assert report["holdout"]["rms_mm"] < 0.1 and report["train"]["rms_mm"] < 0.1
    capsys.readouterr()
    # A real run has no true tips: said, not guessed.
    (tmp_path / "csv_only").mkdir()
    assert main(["identify", "--robot", str(robot), "--data", str(tmp_path / "csv_only"),
                 "--out", str(tmp_path / "f.toml")]) == 2
    assert "no run.mcap" in capsys.readouterr().err


def test_a_marker_off_the_tip_is_fitted_where_it_sits(tmp_path, capsys):
    """The tracker follows a marker 30 mm out from the tip, 10 mm back along it: fitted with
    --fit-marker-offset (as well as its standard errors say: along the tip's axis it trades
    with the last section's length), and what --predict gives is that marker's path; without
    it the same recording fits far worse."""
    import dataclasses

    global TRUE
    robot = tmp_path / "robot.toml"
    robot.write_text(ROBOT)
    model = model_from_config(load_config(robot))
    plain = TRUE
    TRUE = dataclasses.replace(plain, marker_offset_m=np.array([0.0, 0.03, -0.01]))
    try:
        write_recording(tmp_path / "train.csv", model, 200, seed=5)
        truth = write_recording(tmp_path / "val.csv", model, 40, seed=6)
    finally:
        TRUE = plain

    def identify(*extra):
        capsys.readouterr()
        assert main(["identify", "--robot", str(robot), "--data", str(tmp_path / "train.csv"),
                     "--val", str(tmp_path / "val.csv"), "--out", str(tmp_path / "f.toml"),
                     "--json", *extra]) == 0
        return json.loads(capsys.readouterr().out)

    without = identify()
    report = identify("--fit-marker-offset")
    p = report["parameters"]
    off = np.abs(np.array(p["marker_offset_m"]) - [0.0, 0.03, -0.01])
    assert np.all(off <= 3 * np.array(p["marker_offset_se_m"]) + 2e-4), (off, p)
    assert off[:2].max() < 2e-3                            # across the tip: within 2 mm
    assert report["holdout"]["rms_mm"] <= 1.2 * np.sqrt(3) * NOISE_M * 1e3
    assert without["holdout"]["rms_mm"] > 2 * report["holdout"]["rms_mm"], without["holdout"]
    predicted = predicted_tips_m(tmp_path / "f.toml", tmp_path / "val.csv",
                                 tmp_path / "pred.csv")
    assert np.sqrt(np.mean(np.sum((predicted - truth) ** 2, axis=1))) < 0.6e-3
