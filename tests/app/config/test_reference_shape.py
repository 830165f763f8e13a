"""A reference given as arcs or tendon lengths is checked as the solver's shapes are: a marker
the camera would not see there is refused at load, naming its section, before anything moves."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from app.config import ConfigError, load_config, loads_config
from app.config.reference_shape import reference_lengths
from app.config.robot_model import model_from_config
from core.camera_model import project
from core.pcc import bend_from_arc
from core.pup import pup_chain_transforms

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock

ROOT = Path(__file__).resolve().parents[3]
# Section 2 bent 80 deg about the camera's side: its tip marker turns edge-on.
EDGE_ON = """
[reference]
arcs = [{length_m = 0.12, curvature_per_m = 0.0, direction_deg = 0.0},
        {length_m = 0.12, curvature_per_m = 11.636, direction_deg = 90.0}]
"""


def test_a_reference_whose_marker_turns_edge_on_is_refused_naming_the_section():
    cfg = loads_config(EDGE_ON)
    with pytest.raises(ConfigError, match=r"reference: the marker of section 2 would face "
                                          r"8\d\.\d deg away from the camera"):
        reference_lengths(cfg, model_from_config(cfg))


def test_the_experiment_refuses_it_with_status_2_and_runs_nothing(tmp_path):
    scenario = tmp_path / "edge_on.toml"
    scenario.write_text(EDGE_ON)
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "app", "experiment", str(scenario), "--out",
                           str(out)], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "section 2" in proc.stderr and not out.exists()


def test_the_tilt_agrees_with_a_second_kinematic_model():
    """The tilt against the PUP (modified Denavit-Hartenberg) chain, an independent model."""
    model = model_from_config(loads_config(""))
    rng = np.random.default_rng(4)
    m = model.marker_offset_m[0]           # every section the same
    for _ in range(50):
        arcs = np.stack([rng.uniform(0.08, 0.2, 2), rng.uniform(0.0, 10.0, 2),
                         rng.uniform(-np.pi, np.pi, 2)], axis=1)
        poses = model.cam_T_base @ pup_chain_transforms(arcs)
        centres = poses[:, :3, 3] + poses[:, :3, :3] @ m
        normals = poses[:, :3, :3] @ (m / np.linalg.norm(m))
        expected = np.degrees([np.arccos(np.clip(-n @ c / np.linalg.norm(c), -1, 1))
                               for c, n in zip(centres, normals, strict=True)])
        got_centres, tilt = model.marker_view(bend_from_arc(*arcs.T))
        np.testing.assert_allclose(got_centres, centres, atol=1e-9)
        np.testing.assert_allclose(np.degrees(tilt), expected, atol=1e-6)
        problems = model.marker_view_problems(bend_from_arc(*arcs.T), max_tilt_deg=40.0)
        inside = [k for k in range(2) if centres[k, 2] > 0 and model.intrinsics.contains(
            project(centres[k], model.intrinsics))]
        turned = [k for k in range(2) if any(f"section {k + 1} would face" in p
                                             for p in problems)]
        assert turned == [k for k in inside if expected[k] > 40.0]


def test_with_a_second_marker_on_the_tip_a_reference_bent_80_deg_to_the_camera_converges():
    """Refused with the tip's own marker only; with the wedge marker of the scenario the loop
    reads the end effector from it (its own marker out of sight) and converges."""
    import dataclasses

    from app.runs.experiment import run_experiment

    cfg = load_config(ROOT / "static" / "scenarios" / "two_sections_toward_camera.toml",
                      need_reference=True)
    alone = dataclasses.replace(cfg, robot=dataclasses.replace(cfg.robot, extra_markers=[]))
    with pytest.raises(ConfigError, match="the marker of section 2 would face"):
        reference_lengths(alone, model_from_config(alone))
    cfg.run = dataclasses.replace(cfg.run, duration_s=14.0)
    result = run_experiment(cfg)
    assert result.metrics["converged"] and result.fault is None
    assert result.metrics["steady_state"]["task_px"] < 1.0
    assert result.metrics["truth"]["tip_error_mm"] < 2.0
    last = result.records[-1]
    # Seen through the extra marker: its own (corners NaN) is not in sight.
    assert last.visible.all() and np.isnan(last.marker_corners[1]).all()
    # The spare markers out of view do not make every frame a full search (measured: 3 of 141).
    full = sum(bool(r.full_frame_search) for r in result.records)
    assert full <= 0.1 * len(result.records), full
