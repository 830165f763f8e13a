"""The loop on a plant it was not built on: a Cosserat rod with gravity, through rendered images."""

import dataclasses
from pathlib import Path

import pytest

from app.config import ConfigError, load_config
from app.experiment import run_experiment
from app.sim_devices import make_sim_devices

ROOT = Path(__file__).resolve().parents[2]


def test_the_loop_converges_on_the_cosserat_plant():
    pytest.importorskip("elastica")
    cfg = load_config(ROOT / "static" / "scenarios" / "two_sections.toml", need_reference=True)
    cfg.sim = dataclasses.replace(cfg.sim, plant="cosserat")
    cfg.run = dataclasses.replace(cfg.run, duration_s=12.0)
    result = run_experiment(cfg)
    m = result.metrics
    assert m["converged"], m
    assert m["steady_state"]["task_px"] < 3 and m["steady_state"]["task_mm"] < 2
    # The true tip (the rod's, not the model's) where the reference puts it.
    assert m["truth"]["tip_error_mm"] < 3.0
    assert m["markers_lost"] == 0


def test_a_missing_pyelastica_is_named_with_its_fix(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_elastica(name, *args, **kwargs):
        if name == "drivers.sim_cosserat" or name.startswith("elastica"):
            raise ImportError(f"No module named {name!r}")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_elastica)
    cfg = load_config(None)
    cfg.sim = dataclasses.replace(cfg.sim, plant="cosserat")
    from app.model import model_from_config
    with pytest.raises(ConfigError, match=r"sim.plant.*\.\[cosserat\]"):
        make_sim_devices(cfg, model_from_config(cfg), lambda: 0.0)
