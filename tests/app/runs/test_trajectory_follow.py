"""Headless Follow: `[reference] trajectory` end to end through rendered images, the issue's
circle (3 cm radius in 20 s before a two-section robot) tracked within 5 mm after the first 2 s,
and a goal beyond reach reported and skipped without a fault."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from app.config import loads_config
from app.runs.experiment import run_experiment
from tests.app.runs.conftest import read_run_mcap

pytestmark = pytest.mark.sim_clock

ROOT = Path(__file__).resolve().parents[3]


def test_the_shipped_circle_is_tracked_within_5_mm_after_the_first_2_s(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "app", "experiment",
                           "static/scenarios/trajectory_circle.toml", "--out", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    tracking = json.loads((out / "metrics.json").read_text())["tracking"]
    assert tracking["skipped"] == 0 and tracking["unreachable"] == []
    assert tracking["cycles"] == 201                  # 2 s to 22 s at 10 Hz
    assert tracking["mean_mm"] < 5.0 and tracking["truth_mean_mm"] < 5.0
    assert tracking["p95_mm"] <= tracking["max_mm"] < 15.0
    assert 0.0 <= tracking["lag_s"] <= 0.5
    assert "tracking after 2 s: mean" in proc.stdout
    # run.mcap's reference shape moves with the goal: its tip on the circle, 3 cm from the
    # centre (in the base frame the camera's x is the base's x), a quarter turn apart at 5 s.
    run = read_run_mcap(out / "run.mcap")
    tips = []
    for _, _, scene in run["/robot/shape"]:
        (ref,) = [e for e in scene.entities if e.id == "reference"]
        last = ref.lines[0].points[-1]
        tips.append([last.x, last.y, last.z])
    tips = np.array(tips)
    assert len(tips) == 221
    quarter = np.linalg.norm(tips[60] - tips[10])       # 1 s and 6 s: 90 degrees of the circle
    assert quarter == pytest.approx(0.03 * np.sqrt(2), abs=0.002)


UNREACHABLE = """
[robot]
sections = 2
[reference]
trajectory = [
  {t_s = 0.0, goal_point_m = [0.03, 0.0, 0.7]},
  {t_s = 3.0, goal_point_m = [0.0, 0.03, 0.7]},
  {t_s = 3.5, goal_point_m = [0.0, 0.5, 0.7]},
  {t_s = 4.0, goal_point_m = [0.0, 0.03, 0.7]},
]
[run]
duration_s = 6.0
start = "reference"
"""


def test_goals_beyond_reach_are_skipped_holding_the_last_reachable_without_a_fault():
    result = run_experiment(loads_config(UNREACHABLE, need_reference=True))
    assert result.fault is None
    tracking = result.metrics["tracking"]
    assert tracking["skipped"] > 0
    (span,) = tracking["unreachable"]
    assert 3.0 < span["from_s"] <= span["to_s"] < 4.0
    assert "beyond its reach" in span["why"]
    # The reference held while they were skipped: the last one reached before them.
    held = [r.reference for r in result.records if span["from_s"] < r.time_s <= span["to_s"]]
    assert held and all(np.allclose(h, held[0]) for h in held)
    assert tracking["cycles"] == 41 - tracking["skipped"]     # 2 s to 6 s, less the skipped
