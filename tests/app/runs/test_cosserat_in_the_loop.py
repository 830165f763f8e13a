"""The loop on a plant it was not built on: a Cosserat rod with gravity, through rendered images."""

import dataclasses
from pathlib import Path

import pytest

from app.config import ConfigError, load_config
from app.devices.sim import make_sim_devices
from app.runs.experiment import run_experiment

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock

ROOT = Path(__file__).resolve().parents[3]


@pytest.mark.parametrize("scenario, truth_mm", [
    ("two_sections.toml", 3.0),
    # Drops, occlusions, latency, friction, backlash; the camera 4 mm and 0.4 deg off, so the
    # true tip is off by about that much where the image says it is right.
    ("realistic_two_sections.toml", 10.0),
])
def test_the_loop_converges_on_the_cosserat_plant(scenario, truth_mm):
    pytest.importorskip("elastica")
    cfg = load_config(ROOT / "static" / "scenarios" / scenario, need_reference=True)
    cfg.sim = dataclasses.replace(cfg.sim, plant="cosserat")
    cfg.run = dataclasses.replace(cfg.run, duration_s=14.0)
    result = run_experiment(cfg)
    m = result.metrics
    assert m["converged"], m
    assert m["steady_state"]["task_px"] < 3 and m["steady_state"]["task_mm"] < 2
    # The true tip (the rod's, not the model's) where the reference puts it.
    assert m["truth"]["tip_error_mm"] < truth_mm
    if scenario == "two_sections.toml":
        assert m["markers_lost"] == 0
    else:   # the faults it meets hold single cycles and never end the run
        assert result.fault is None
        dropped = sum(r.frame_time_s is None for r in result.records)
        unseen = sum(r.frame_time_s is not None and not r.visible.all() for r in result.records)
        assert dropped >= 1 and unseen >= 1, (dropped, unseen)   # the seed's draw met both


def test_a_niti_robot_of_fixed_length_sections_converges_on_the_cosserat_plant():
    """static/scenarios/niti_three_sections_cosserat.toml: a stiff rod hanging under gravity,
    nine tendons from the base, each with its slack and its stretch; the loop takes the slack
    up (core.servo.laws.LawContext.take_up) and converges through rendered images."""
    pytest.importorskip("elastica")
    cfg = load_config(ROOT / "static" / "scenarios" / "niti_three_sections_cosserat.toml",
                      need_reference=True)
    cfg.run = dataclasses.replace(cfg.run, duration_s=7.0)
    m = run_experiment(cfg).metrics
    assert m["converged"] and m["markers_lost"] == 0, m["steady_state"]
    assert m["steady_state"]["task_px"] < 3 and m["steady_state"]["config_px"] < 3
    assert m["truth"]["tip_error_mm"] < 3.0


def test_a_missing_pyelastica_is_named_with_its_fix(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_elastica(name, *args, **kwargs):
        if name == "drivers.sim.cosserat_plant" or name.startswith("elastica"):
            raise ImportError(f"No module named {name!r}")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_elastica)
    cfg = load_config(None)
    cfg.sim = dataclasses.replace(cfg.sim, plant="cosserat")
    from app.config.robot_model import model_from_config
    with pytest.raises(ConfigError, match=r"sim.plant.*\.\[cosserat\]"):
        make_sim_devices(cfg, model_from_config(cfg), lambda: 0.0)


def test_a_reference_out_of_reach_ends_in_a_hold_that_names_the_section():
    """Forced past the load check (which refuses it), a section asked to be near its rest
    length and bent: the rod cannot, the loop notices the error no longer falls and holds."""
    pytest.importorskip("elastica")
    import numpy as np

    from app.config import ReferenceConfig
    from app.config.reference_shape import reference_lengths
    from app.config.robot_model import model_from_config
    from app.control.loop import Mode
    from core.tendons import lengths_from_arc

    cfg = load_config(ROOT / "static" / "scenarios" / "two_sections.toml", need_reference=True)
    cfg.sim = dataclasses.replace(cfg.sim, plant="cosserat")
    cfg.robot = dataclasses.replace(cfg.robot, reach_rest_length_m=0.2, reach_bend_coupling=0.4)
    cfg.run = dataclasses.replace(cfg.run, duration_s=40.0)
    lengths = np.vstack([lengths_from_arc(0.185, 2.5, 0.0, 0.02),
                         lengths_from_arc(0.12, 3.0, np.pi, 0.02)])
    cfg.reference = ReferenceConfig(tendon_lengths_m=lengths.tolist())
    with pytest.raises(ConfigError, match="section 1 cannot hold its shape"):
        reference_lengths(cfg, model_from_config(cfg))
    result = run_experiment(cfg, ref_lengths=lengths)
    assert result.fault is not None and result.fault.startswith(
        "section 1 cannot reach its reference"), result.fault
    assert result.records[-1].mode is Mode.FAULT
    t_fault = result.records[-1].time_s
    # The motors need about 6 s to pay the tendons out; then the timeout (4 s) and a margin.
    assert t_fault < 20.0, t_fault
