"""`identify` for sections of fixed length (robot.extensible = false, core.tendon_statics): on a
simulated recording with a known answer, and on a real robot's (the Continuum Robotics Lab's
FTDCR v4, tests/data/crl_ftdcr_v4)."""

import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest

from app.cli.main import main
from app.config import ConfigError, load_config, loads_config
from app.config.robot_model import model_from_config, robot_geometry
from app.runs.robot_identification import lengths_at_zero_m
from core.identification import Kinematics, predict_tips
from tests.app.runs.conftest import identify_report, predicted_tips_m
from tests.benchmarks.bench_identify import drawn_extensible

pytestmark = pytest.mark.sim_clock

REPO = Path(__file__).resolve().parents[3]
CRL = REPO / "tests" / "data" / "crl_ftdcr_v4"
NITI = REPO / "static" / "robots" / "niti_three_sections_from_base.toml"

ROBOT = """[robot]
sections = 3
routing = "from_base"
extensible = false
tendon_radius_m = 0.0045

[[robot.section]]
length_m = 0.06
tendon_angles_deg = [90.0, 210.0, 330.0]

[[robot.section]]
length_m = 0.065
tendon_angles_deg = [120.0, 240.0, 0.0]

[[robot.section]]
length_m = 0.07
tendon_angles_deg = [150.0, 270.0, 30.0]

[devices.actuator]
ids = [[1, 2, 3], [4, 5, 6], [7, 8, 9]]
"""
LENGTHS_M = np.array([0.06, 0.065, 0.07])
NOISE_M = 0.0005
# Angle offsets of a few degrees, radii 5-10 % off, each tendon's slack (positive) or
# pretension (negative) within a mm or so, the middle section softer and the last stiffer.
TRUE = Kinematics(np.array([0.4, -0.3, 1.9]), np.array([0.12, 0.35, 0.8]),
                  np.deg2rad([2.0, -3.0, 4.0]), np.array([1.07, 0.93, 1.09]),
                  np.array([[0.8, -0.3, 1.2], [0.1, 1.4, -0.4], [0.6, -0.2, 0.9]]) * 1e-3,
                  np.zeros(3), np.log([1.0, 0.8, 1.3]), float(np.log(40.0)))


def write_recording(path, model, rows: int, seed: int) -> np.ndarray:
    """rows of a lab's bending patterns: each section's tendons pulled as cos(psi - phi) up to
    4 mm, all of them by -1 to 1.5 mm more (paid out or pretensioned: some go slack); returns
    the true tips (R, 3) m, noise-free."""
    rng = np.random.default_rng(seed)
    angles = np.array(model.tendons.angles_rad)[None]
    amplitude = rng.uniform(0.0, 4e-3, (rows, 3, 1))
    direction = rng.uniform(0.0, 2 * np.pi, (rows, 3, 1))
    pulls = amplitude * np.cos(angles - direction) + rng.uniform(-1e-3, 1.5e-3, (rows, 3, 1))
    tips = predict_tips(TRUE, model.tendons.paths(), lengths_at_zero_m(model, LENGTHS_M), pulls,
                        LENGTHS_M)
    measured = tips + rng.normal(0, NOISE_M, tips.shape)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow([f"servo_{i}_mm" for i in range(1, 10)] + ["tip_x", "tip_y", "tip_z"])
        for d, tip in zip(pulls, measured, strict=True):
            w.writerow([f"{v * 1e3:.4f}" for v in d.ravel()] + [f"{v * 1e3:.4f}" for v in tip])
    return tips


def test_identify_recovers_the_angles_radii_and_slack_of_an_inextensible_robot(tmp_path,
                                                                              capsys):
    robot = tmp_path / "robot.toml"
    robot.write_text(ROBOT)
    model = robot_geometry(load_config(robot).robot)
    write_recording(tmp_path / "train.csv", model, 300, seed=1)
    truth = write_recording(tmp_path / "val.csv", model, 80, seed=2)
    report = identify_report(capsys, "--robot", robot, "--data", tmp_path / "train.csv",
                             "--val", tmp_path / "val.csv", "--out", tmp_path / "fitted.toml")
    p = report["parameters"]
    assert p["sections"] == "inextensible"
    want = np.rad2deg(TRUE.angle_offsets_rad - TRUE.angle_offsets_rad[0])
    np.testing.assert_allclose(p["angle_offsets_deg"], want, atol=1.0)
    np.testing.assert_allclose(p["tendon_radius_m"], 0.0045 * TRUE.radius_gains, rtol=0.03)
    # The slack, where the extensible model's zero offsets traded with the base pose: a pull
    # all three of a section's tendons share is slack taken up, not length.
    np.testing.assert_allclose(p["zero_offsets_mm"], TRUE.zero_offsets_m * 1e3, atol=0.3)
    assert report["undetermined"] == []        # paid out and pulled: each slack shows
    np.testing.assert_allclose(p["bending_stiffness_ratio"], [1.0, 0.8, 1.3], rtol=0.1)
    noise_rms_mm = np.sqrt(3) * NOISE_M * 1e3
    assert report["holdout"]["rms_mm"] <= 1.2 * noise_rms_mm, report["holdout"]
    # The fitted file predicts alone (its effective radii, stiffness ratios, slack).
    fitted = load_config(tmp_path / "fitted.toml")
    assert fitted.identified.bending_stiffness_ratio[0] == 1.0
    assert not fitted.robot.extensible
    # The controller's model of the fitted file servoes on the statics identified (its shape
    # Jacobian that of tendons that stretch), the drawn file's on the stiff map.
    ratios = model_from_config(fitted).tendons.stiffness_ratios
    np.testing.assert_allclose(ratios[0], p["bending_stiffness_ratio"], rtol=1e-5)
    assert ratios[1] == pytest.approx(p["tendon_stiffness_ratio"], rel=1e-5)
    assert model_from_config(load_config(robot)).tendons.stiffness_ratios is None
    predicted = predicted_tips_m(tmp_path / "fitted.toml", tmp_path / "val.csv",
                                 tmp_path / "pred.csv")
    assert np.sqrt(np.mean(np.sum((predicted - truth) ** 2, axis=1))) < 0.4e-3


def test_a_real_robot_is_predicted_within_4_percent_of_its_length_held_out(tmp_path, capsys):
    """The lab's recording: trained on its single-section and pair sweeps, held out on its
    three-section ones. The same robot drawn extensible (a section as long as its tendons
    say) predicts it almost twice as badly."""
    def identify(robot, *extra):
        capsys.readouterr()
        assert main(["identify", "--robot", str(robot), "--data", str(CRL / "train.csv"),
                     "--val", str(CRL / "val.csv"), "--out", str(tmp_path / "f.toml"),
                     "--fit-marker-offset", "--json", *extra]) == 0
        return json.loads(capsys.readouterr().out)

    report = identify(NITI, "--repeat-tolerance-mm", "0.1")
    held = report["holdout"]
    assert held["rms_percent"] <= 4.0, held
    assert report["train"]["rms_mm"] < held["rms_mm"]
    # The floor: the tip's scatter over rows whose nine servos read within 0.1 mm of each
    # other (the recording repeats no command exactly); some 4 mm, beside the 7.3 held out.
    assert report["floor_pairs"] > 50 and 2.0 < report["floor_mm"] < held["rms_mm"]
    assert set(report["by_label"]) >= {"rep1_all3_spiral_dir0", "rep1_all3_scurve_dir0"}
    drawn = load_config(NITI)
    extensible = tmp_path / "extensible.toml"
    extensible.write_text(drawn_extensible(NITI.read_text()))
    other = identify(extensible)
    assert other["holdout"]["rms_percent"] > 1.5 * held["rms_percent"], other["holdout"]
    assert drawn.robot.inextensible_lengths_m() == [0.06, 0.0625, 0.064]


def test_a_robot_of_fixed_length_sections_loads_with_every_plant_and_tracking(tmp_path):
    """Both plants and every tracking take it; the reach model (of extensible sections: what
    the tendons hold as a section shortens) and a mix of sections are refused by their keys."""
    from app.config import loads_config

    text = NITI.read_text()
    for camera in ("windows", "full_frame", "markerless"):
        for plant in ("pcc", "cosserat"):
            loads_config(text.replace("[camera]\n", f"[camera]\ntracking = \"{camera}\"\n")
                         + f"\n[sim]\nplant = \"{plant}\"\n")
    # The twin's file: its spools' zero is the straight robot, taut (the pretension pulled).
    from app.devices.tendon_calibration import load_tendon_calibration

    twin = load_config(REPO / "static" / "robots" / "twin_niti_three_sections.toml")
    spools = load_tendon_calibration(twin)
    np.testing.assert_allclose(spools.length_at_zero_m,
                               model_from_config(twin).retracted_lengths())
    with pytest.raises(ConfigError, match="robot.reach_bend_coupling: the reach model"):
        loads_config(text.replace("extensible = false\n", "extensible = false\n"
                                  "reach_rest_length_m = 0.1\nreach_bend_coupling = 0.5\n"
                                  "length_min_m = 0.05\n"))
    model = model_from_config(load_config(NITI))
    assert model.fixed_lengths_m == (0.06, 0.0625, 0.064)
    robot = tmp_path / "robot.toml"
    for text, key in (
            (ROBOT.replace("length_m = 0.065\n", ""), "robot.section\\[1\\].length_m: section 2 "
                                                      "is inextensible"),
            (ROBOT.replace("length_m = 0.065\n", "extensible = true\n"),
             "robot.section\\[1\\].extensible: every section extensible or none"),
            ("[robot]\nsections = 2\nlength_m = 0.1\n", "robot.length_m: is the length of an "
                                                       "inextensible section"),
            ("[robot]\nsections = 1\nextensible = false\nlength_m = 1.5\n", "robot.length_m")):
        robot.write_text(text)
        with pytest.raises(ConfigError, match=key):
            load_config(robot).robot.inextensible_lengths_m()


def test_identify_on_simulated_runs_of_a_fixed_length_robot_finds_the_plants_parameters(
        tmp_path, capsys):
    """Three experiments of static/scenarios/niti_three_sections.toml (the PCC plant's statics:
    radii 10 % over the model's, E I / L of each section, tendons of 10 kN/m, each tendon's
    slack): identify from where its motors were and its true tips finds the radii, the
    stiffness ratios (L_1 / L_k) and the tendons' k d^2 / K_1, and each tendon's slack but for a
    common shift of each section's three, which it says the recording leaves free: the laws
    kept every tendon taut, and a common pull of three taut tendons bends nothing."""
    from app.runs.experiment import run_experiment

    base = (REPO / "static/scenarios/niti_three_sections.toml").read_text()
    directions = ([20.0, 200.0, 90.0], [120.0, 300.0, 250.0], [240.0, 20.0, 160.0])
    runs = []
    for i, (a, b, c) in enumerate(directions):
        turns = iter((a, b, c))
        text = re.sub(r"direction_deg = [0-9.]+", lambda m, it=turns: f"direction_deg = "
                      f"{next(it)}", base).replace("duration_s = 20", "duration_s = 8")
        cfg = loads_config(text, need_reference=True)
        (tmp_path / f"r{i}").mkdir()
        run_experiment(cfg, mcap_path=tmp_path / f"r{i}" / "run.mcap")
        runs.append(str(tmp_path / f"r{i}"))
    capsys.readouterr()
    assert main(["identify", "--robot", str(NITI), "--data", *runs, "--out",
                 str(tmp_path / "fitted.toml"), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    p = report["parameters"]
    np.testing.assert_allclose(p["tendon_radius_m"], [0.00495] * 3, rtol=0.005)
    lengths = np.array([0.06, 0.0625, 0.064])
    np.testing.assert_allclose(p["bending_stiffness_ratio"], lengths[0] / lengths, rtol=0.01)
    stiffness = 1e4 * 0.00495 ** 2 / (2.45e-3 / 0.06)              # k d_1^2 / K_1
    assert p["tendon_stiffness_ratio"] == pytest.approx(stiffness, rel=0.02)
    slack = np.array(loads_config(base, need_reference=True).sim.tendon_slack_m) * 1e3
    found = np.array(p["zero_offsets_mm"])
    np.testing.assert_allclose(found - found.mean(1, keepdims=True),
                               slack - slack.mean(1, keepdims=True), atol=0.02)
    assert report["undetermined"] == [[f"section {k} tendon {j}'s zero offset"
                                       for j in (1, 2, 3)] for k in (1, 2, 3)]
    assert report["holdout"]["rms_mm"] < 0.05
    # The fitted file (its model with the identified statics) identifies again from the runs.
    again = identify_report(capsys, "--robot", tmp_path / "fitted.toml", "--data", *runs,
                            "--out", tmp_path / "again.toml")
    np.testing.assert_allclose(again["parameters"]["tendon_radius_m"], [0.00495] * 3,
                               rtol=0.005)
