"""Global convergence: >= 50 random reachable references (S-shapes and near-limit lengths included),
2 and 3 sections, each from fully retracted, through rendered images; all converge and no setpoint
ever leaves the length limits or the speed limit."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from app.config import ReferenceConfig, RunConfig, load_config, validate
from app.runs.experiment import run_experiment
from app.runs.paper_protocol import reference_space
from core.reference_sampler import sample_reference

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock

ROOT = Path(__file__).resolve().parents[3]
KINDS = ["plain", "s_shape", "near_limit"]
CASES = [(n, kind, i) for n in (2, 3) for kind in KINDS for i in range(9 if kind == "plain" else 8)]
assert len(CASES) >= 50


@pytest.mark.parametrize("sections, kind, index", CASES)
def test_random_reference_converges_within_limits(sections, kind, index):
    base = load_config(ROOT / "static/scenarios" /
                       ("two_sections.toml" if sections == 2 else "three_sections.toml"))
    rng = np.random.default_rng([sections, KINDS.index(kind), index])
    lengths, bends = sample_reference(rng, reference_space(base), s_shape=kind == "s_shape",
                                      near_limit=kind == "near_limit")
    if kind == "s_shape":
        phi = np.arctan2(bends[:, 2], bends[:, 1])
        assert np.all(np.cos(np.diff(phi)) < -0.5)   # consecutive sections bend opposite ways
    cfg = validate(dataclasses.replace(
        base, reference=ReferenceConfig(tendon_lengths_m=lengths.tolist()),
        run=RunConfig(duration_s=16.0),
        sim=dataclasses.replace(base.sim, seed=index)), need_reference=True)
    result = run_experiment(cfg)
    m = result.metrics
    assert m["converged"], m
    assert m["steady_state"]["config_px"] < 5.0
    lim = cfg.robot
    setpoints = np.array([r.setpoint_m for r in result.records])
    assert np.all(np.isfinite(setpoints))
    assert np.all(setpoints >= lim.length_min_m - 1e-12)
    assert np.all(setpoints <= lim.length_max_m + 1e-12)
    dt = 1.0 / cfg.controller.rate_hz
    steps = np.abs(np.diff(setpoints, axis=0))
    assert np.all(steps <= cfg.controller.max_tendon_speed_mps * dt + 1e-12)
