"""The reach model identified from the Cosserat plant agrees with the rod's physics, and the rod
holds exactly the shapes it says."""

import dataclasses

import numpy as np
import pytest

from app.config import load_config
from app.config.robot_model import model_from_config
from app.devices.sim import make_sim_devices
from core.reach import Reach
from core.tendons import lengths_from_arc

pytest.importorskip("elastica")

from app.runs.reach_identification import identify_reach  # noqa: E402

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock


def cosserat_config(gravity=0.0):
    cfg = load_config(None)
    cfg.sim = dataclasses.replace(cfg.sim, plant="cosserat", cosserat=dataclasses.replace(
        cfg.sim.cosserat, gravity_mps2=gravity))
    return cfg


def test_the_identified_coupling_is_the_rods():
    cfg = cosserat_config()
    reach, points = identify_reach(cfg, pulls_m=(0.17, 0.13))
    c = cfg.sim.cosserat
    d_true = cfg.robot.tendon_radius_m * (1 + cfg.sim.tendon_radius_error)
    # k = d^2 EA / (2 EI) for the rod's tendons, seen through the model's radius d (the
    # tendon-length excess scales with the radius the lengths are computed with).
    k_rod = d_true**2 * c.axial_stiffness_n / (2 * c.bending_stiffness_nm2)
    k_model = k_rod * cfg.robot.tendon_radius_m / d_true
    assert reach.bend_coupling == pytest.approx(k_model, rel=0.08)
    assert reach.rest_length_m == pytest.approx(cfg.robot.length_max_m, abs=0.003)
    assert len(points) == 6      # 2 pulls x (2 slack towards a tendon + 1 between two)


@pytest.mark.parametrize("margin_mm, holds", [(3.0, True), (-3.0, False)])
def test_the_rod_holds_what_the_model_allows_and_not_more(margin_mm, holds):
    cfg = cosserat_config()
    cfg.robot = dataclasses.replace(cfg.robot, sections=1)
    d = cfg.robot.tendon_radius_m
    reach = Reach(0.2, 0.44)
    s, phi = 0.16, np.deg2rad(40.0)
    # The bend whose tightest tendon is margin_mm inside (or outside) the edge.
    theta = (reach.bend_coupling * (0.2 - s) - margin_mm * 1e-3) / (
        d * np.max(-np.cos(phi - np.deg2rad([90, 210, 330]))))
    lengths = lengths_from_arc(s, theta / s, phi, d)[None, :]
    assert np.min(reach.margins_m(lengths)) == pytest.approx(margin_mm * 1e-3, abs=1e-9)
    world = make_sim_devices(cfg, model_from_config(cfg), lambda: 0.0,
                             start_lengths_m=lengths).plant
    world.advance_to(3.0)
    assert bool(np.all(world.tensions_n() > 0)) is holds


def test_the_cli_refuses_a_plant_without_coupling(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[3]
    proc = subprocess.run([sys.executable, "-m", "app", "calibrate", "reach", "--out",
                           str(tmp_path / "reach.toml")], cwd=root, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2 and "sim.plant" in proc.stderr
    assert not (tmp_path / "reach.toml").exists()
