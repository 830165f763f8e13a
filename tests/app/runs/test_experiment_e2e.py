"""The closed loop end to end through rendered images and real marker detection."""

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from app.config import load_config, loads_config
from app.config.robot_model import model_from_config
from app.control.clock import SimClock
from app.control.loop import ControlLoop, LoopSettings
from app.devices.sim import make_sim_devices
from drivers.interfaces import Frame
from tests.app.runs.conftest import METRIC_KEYS, experiment_command, two_sections_scenario

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock

ROOT = Path(__file__).resolve().parents[3]


def test_cli_experiment_writes_metrics_log_and_plot(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.run(experiment_command(two_sections_scenario(tmp_path, 15.0), out),
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert METRIC_KEYS <= set(m)
    assert set(m["steady_state"]) == {"task_px", "task_mm", "config_px", "config_mm"}
    assert set(m["rise_time_s"]) == set(m["settling_time_s"]) == {"stringent", "relaxed"}
    assert set(m["truth"]) == {"tip_error_mm", "shape_error_mm", "estimate_backbone_mm"}
    assert m["converged"] and m["steady_state"]["task_px"] < 3 and m["steady_state"]["task_mm"] < 2
    assert m["truth"]["tip_error_mm"] < 3.0
    # The state estimate's own error: the estimated backbone against the true one (0.34 mm).
    assert 0.0 < m["truth"]["estimate_backbone_mm"] < 1.0
    assert m["cycles"] == 151 and m["sim_seconds"] == 15.0
    lines = (out / "log.csv").read_text().splitlines()
    assert len(lines) == 152 and lines[0].startswith("time_s,mode")
    png = (out / "plot.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 50_000


def test_a_tapered_robot_with_four_tendons_routed_from_the_base_converges(tmp_path):
    """static/scenarios/tapered_three_sections.toml through rendered images: three sections of
    their own radius and length range, four tendons a section, twelve motors at the base."""
    scenario = tmp_path / "tapered.toml"
    scenario.write_text((ROOT / "static/scenarios/tapered_three_sections.toml").read_text()
                        + "\n[run]\nduration_s = 15.0\n")
    out = tmp_path / "out"
    proc = subprocess.run(experiment_command(scenario, out), cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["converged"] and m["steady_state"]["task_px"] < 1.0, m["steady_state"]
    assert m["truth"]["tip_error_mm"] < 2.0 and m["truth"]["estimate_backbone_mm"] < 1.5
    header = (out / "log.csv").read_text().splitlines()[0].split(",")
    assert {"cmd_l14_m", "est_l34_m"} <= set(header) and "cmd_l35_m" not in header
    cfg = load_config(scenario, need_reference=True)
    model = model_from_config(cfg)
    rows = np.genfromtxt(out / "log.csv", delimiter=",", names=True, dtype=None,
                         encoding=None)
    commands = np.column_stack([rows[f"cmd_l{k}{i}_m"] for k in range(1, 4)
                                for i in range(1, 5)])             # (cycles, 12) motor order
    low, high = model.stops_m()
    assert np.all(commands >= low.ravel() - 1e-9) and np.all(commands <= high.ravel() + 1e-9)
    # Every command is a shape's tendon lengths: nothing in the null space (no tendon slack).
    assert np.abs(commands @ model.tendons.null_space()).max() < 1e-5


def test_a_niti_robot_of_fixed_length_sections_converges_and_holds_its_pretension():
    """static/scenarios/niti_three_sections.toml through rendered images: three sections that
    keep their length, nine tendons from the base, each with its own slack, on the PCC plant's
    slack-aware statics. The shape converges, and at the end every tendon is taut on the plant
    (the law takes a slack one up against the shape the image shows)."""
    from app.runs.experiment import run_experiment

    cfg = load_config(ROOT / "static/scenarios/niti_three_sections.toml", need_reference=True)
    cfg.run.duration_s = 12.0
    result = run_experiment(cfg)
    m = result.metrics
    assert m["converged"] and m["markers_lost"] == 0, m["steady_state"]
    assert m["steady_state"]["task_px"] < 3 and m["steady_state"]["task_mm"] < 3
    assert m["truth"]["tip_error_mm"] < 3.0
    from app.devices.sim import sim_robot_params
    from core.tendon_statics import bend_of_lengths

    model = model_from_config(cfg)
    params = sim_robot_params(cfg, model)
    true = params.true_tendons
    fixed = np.array(true.fixed_lengths_m)
    own = result.records[-1].setpoint_m + params.slack_m
    _, tension = bend_of_lengths(true.paths(),
                                 fixed, own.ravel(), params.backbone_bending_stiffness_nm2
                                 / fixed, params.tendon_stiffness_n_per_m)
    assert np.all(tension > 0.5), tension


def test_cli_refuses_unknown_key_with_status_2_and_runs_nothing(tmp_path):
    scenario = tmp_path / "bad.toml"
    scenario.write_text("[controller]\ngian = 0.5\n[reference]\n"
                        "tendon_lengths_m = [[0.1, 0.1, 0.1], [0.1, 0.1, 0.1]]\n")
    out = tmp_path / "out"
    proc = subprocess.run(experiment_command(scenario, out), cwd=ROOT, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2
    assert "controller.gian" in proc.stderr
    assert not out.exists()


def test_estimator_follows_the_image_not_the_world():
    """No ground truth path: show the loop images of shape A while the world is at shape B."""
    cfg = load_config(None)
    model = model_from_config(cfg)
    clock = SimClock()
    shape_a = np.array([[0.12, 0.16, 0.15], [0.16, 0.12, 0.14]])
    shape_b = np.full((2, 3), 0.1)
    dev = make_sim_devices(cfg, model, clock.now, shape_b)
    color, depth = dev.renderer.render(
        __import__("core.tendons", fromlist=["x"]).bend_from_lengths(shape_a, 0.022))

    class Spoof:
        intrinsics = model.intrinsics

        def read(self, timeout_s):
            return Frame(clock.now(), color, depth, 0.001, model.intrinsics)

        def close(self):
            pass

    loop = ControlLoop(model, Spoof(), dev.actuator, clock, LoopSettings())
    rec = loop.step()
    # The model's radius is 10 % off, so the bend estimated from shape A's image is A's bend
    # scaled by 1.1 in tendon-length differences: lengths are compared through the arc length.
    np.testing.assert_allclose(rec.estimated_lengths_m.mean(axis=1), shape_a.mean(axis=1),
                               atol=2e-3)
    assert np.abs(rec.estimated_lengths_m.mean(axis=1) - 0.1).min() > 0.02


def test_three_sections_converge_through_images():
    from app.runs.experiment import run_experiment
    cfg = load_config(ROOT / "static/scenarios/three_sections.toml", need_reference=True)
    cfg.run.duration_s = 15.0
    m = run_experiment(cfg).metrics
    assert m["converged"] and m["markers_lost"] == 0
    assert m["steady_state"]["task_px"] < 5 and m["steady_state"]["task_mm"] < 3


def test_gravity_sag_is_compensated_by_the_loop():
    from app.runs.experiment import run_experiment
    text = (ROOT / "static/scenarios/two_sections.toml").read_text()
    cfg = loads_config(text + "\n[sim]\ngravity_sag = 0.2\n[run]\nduration_s = 15.0\n",
                       need_reference=True)
    m = run_experiment(cfg).metrics
    assert m["converged"] and m["steady_state"]["task_px"] < 3
