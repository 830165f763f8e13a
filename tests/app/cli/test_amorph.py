import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from app.config import ConfigError, load_config, loads_config
from app.runs.experiment import run_experiment

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock

ROOT = Path(__file__).resolve().parents[3]
KEYS = {"reachable", "reason", "arcs", "tips_camera_m", "features", "residual_mm", "residual_px",
        "clearance_mm", "solve_ms"}


def amorph(*args):
    proc = subprocess.run([sys.executable, "-m", "app", "amorph", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    return proc.returncode, proc.stdout, proc.stderr


def test_json_answer_for_a_pixel_goal():
    rc, out, _ = amorph("--goal-pixel", "700", "400", "--goal-depth-m", "0.66", "--json")
    assert rc == 0
    ans = json.loads(out)
    assert KEYS <= set(ans) and ans["reachable"] and ans["reason"] is None
    assert len(ans["arcs"]) == 2 and set(ans["arcs"][0]) == {"length_m", "curvature_per_m",
                                                             "direction_deg"}
    assert ans["residual_px"] < 0.5 and ans["residual_mm"] < 0.5 and ans["clearance_mm"] is None
    tip = np.array(ans["tips_camera_m"][-1])
    np.testing.assert_allclose(910 * tip[:2] / tip[2] + [640, 360], [700, 400], atol=0.5)


def test_plane_and_obstacles_and_scenario():
    rc, out, _ = amorph("--scenario", "static/scenarios/three_sections.toml", "--goal-point-m",
                        "0.02", "0.02", "0.93", "--obstacles",
                        "static/scenarios/obstacles_box.toml", "--balance", "length", "--json")
    ans = json.loads(out)
    assert rc == 0 and ans["reachable"] and len(ans["arcs"]) == 3
    assert ans["clearance_mm"] >= 35.0 - 1e-3
    rc, out, _ = amorph("--goal-pixel", "720", "420", "--plane", "--json")
    assert rc == 0 and json.loads(out)["reachable"]


def test_unreachable_answers_with_status_0():
    rc, out, _ = amorph("--goal-point-m", "0", "0.5", "0.7", "--json")
    ans = json.loads(out)
    assert rc == 0 and not ans["reachable"] and "reach" in ans["reason"]


@pytest.mark.parametrize("args, words", [
    (["--goal-pixel", "5000", "10", "--plane", "--json"], "outside"),
    (["--goal-point-m", "nan", "0", "0.7", "--json"], "finite"),
    (["--goal-point-m", "0", "0", "-0.7", "--json"], "behind the camera"),
])
def test_invalid_goal_status_2_with_reason(args, words):
    rc, out, _ = amorph(*args)
    assert rc == 2 and words in json.loads(out)["reason"]


@pytest.mark.parametrize("args", [
    ["--goal-pixel", "700", "400", "--json"],                        # no depth, no plane
    ["--goal-point-m", "0", "0", "0.7", "--plane", "--json"],        # plane without a pixel
    ["--goal-point-m", "0", "0", "0.7", "--scenario", "nope.toml"],
])
def test_invalid_arguments_status_2(args):
    rc, _, err = amorph(*args)
    assert rc == 2 and err


def test_experiment_from_a_goal_converges():
    cfg = load_config(ROOT / "static/scenarios/goal_pixel_plane.toml", need_reference=True)
    cfg.run.duration_s = 15.0
    m = run_experiment(cfg).metrics
    assert m["converged"] and m["steady_state"]["task_px"] < 3


def test_goal_reference_errors_name_the_key():
    with pytest.raises(ConfigError, match=r"reference\.goal_pixel"):
        loads_config("[reference]\ngoal_pixel = [700.0, 400.0]\n", need_reference=True)
    with pytest.raises(ConfigError, match=r"reference\.balance"):
        loads_config("[reference]\ngoal_point_m = [0.0, 0.0, 0.7]\nbalance = 'even'\n",
                     need_reference=True)
    with pytest.raises(ConfigError, match="reference"):
        loads_config("[reference]\ngoal_point_m = [0.0, 0.0, 0.7]\n"
                     "tendon_lengths_m = [[0.1, 0.1, 0.1], [0.1, 0.1, 0.1]]\n",
                     need_reference=True)
    cfg = loads_config("[reference]\ngoal_point_m = [0.0, 0.5, 0.7]\n", need_reference=True)
    with pytest.raises(ConfigError, match="cannot be reached"):
        run_experiment(cfg)
