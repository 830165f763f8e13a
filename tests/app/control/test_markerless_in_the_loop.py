"""`[camera] tracking = "markerless"` in the control loop: the robot, drawn without markers,
servoes to its reference through rendered depth alone; a section the fit does not trust is held
as a lost marker is, and faults after the timeout, naming the section and why."""

import dataclasses
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.config import load_config
from app.control.loop import Mode
from app.runs.experiment import run_experiment
from core.perception import detect_markers, make_detector

pytestmark = pytest.mark.sim_clock

ROOT = Path(__file__).resolve().parents[3]


def test_the_robot_without_markers_servoes_through_its_depth():
    cfg = load_config(ROOT / "static" / "scenarios" / "markerless_two_sections.toml",
                      need_reference=True)
    cfg.run = dataclasses.replace(cfg.run, duration_s=10.0)
    result = run_experiment(cfg, keep_images=True)
    first = result.records[0].color_bgr
    assert detect_markers(cv2.cvtColor(first, cv2.COLOR_BGR2GRAY), make_detector())[1] == []
    assert all(np.isnan(r.marker_corners).all() for r in result.records)  # none was found
    assert result.metrics["converged"]
    assert result.metrics["truth"]["tip_error_mm"] < 2.0
    assert result.metrics["truth"]["estimate_backbone_mm"] < 1.5


def test_hybrid_a_marker_hidden_by_a_cable_no_longer_loses_its_section():
    """Markers on the robot and tracking = "markerless": a cable across a marker in a third of
    the frames. Markers alone hold those cycles; the hybrid keeps every section."""
    cfg = load_config(ROOT / "static" / "scenarios" / "two_sections.toml", need_reference=True)
    cfg.run = dataclasses.replace(cfg.run, duration_s=10.0)
    cfg.sim = dataclasses.replace(cfg.sim, marker_occlusion_rate=0.3)
    markers = run_experiment(cfg)
    cfg.camera = dataclasses.replace(cfg.camera, tracking="markerless")
    hybrid = run_experiment(cfg)
    hidden = [r for r in markers.records[1:] if not r.visible.all()]
    assert len(hidden) > 0.15 * len(markers.records)
    assert all(r.visible.all() for r in hybrid.records)
    found = sum(int(np.isfinite(r.marker_corners[:, 0, 0]).sum()) for r in hybrid.records)
    assert found > 0.8 * 2 * len(hybrid.records)       # ... while the markers anchored it
    assert hybrid.metrics["converged"] and hybrid.metrics["truth"]["tip_error_mm"] < 2.0


class DepthThatDies:
    """The simulated camera whose depth stops (a cable pulled on its depth stream's side):
    from frame `after` on, every depth pixel reads 0 (no depth)."""

    def __init__(self, camera, after: int):
        self.camera, self.after, self.frames = camera, after, 0

    def __getattr__(self, name):
        return getattr(self.camera, name)

    def read(self, timeout_s):
        frame = self.camera.read(timeout_s)
        if frame is not None:
            self.frames += 1
            if self.frames > self.after:
                frame = dataclasses.replace(frame, depth_raw=np.zeros_like(frame.depth_raw))
        return frame


def test_sections_not_trusted_hold_then_fault_naming_them():
    from tests.app.control.conftest import make_loop, run

    loop, clock, dev, ref = make_loop(markerless=True)
    loop.camera = DepthThatDies(loop.camera, after=5)
    loop.submit("set_reference", ref)
    loop.submit("start")
    recs = run(loop, clock, 5)
    assert all(r.visible.all() for r in recs) and all(r.commanded for r in recs[1:])
    held = run(loop, clock, 3, start=5)
    assert all(not r.commanded and r.mode is Mode.RUNNING for r in held)
    assert held[0].message.startswith("section 1 (has no depth points near where it should "
                                      "be), 2 (has no depth points")
    assert held[0].message.endswith("not seen: holding this cycle")
    setpoint = held[0].setpoint_m
    later = run(loop, clock, 12, start=8)
    assert later[-1].mode is Mode.FAULT
    assert "lost for more than 1 s" in later[-1].message and "section 1" in later[-1].message
    assert all(np.array_equal(r.setpoint_m, setpoint) for r in later)    # nothing moved


def test_the_configured_trust_is_the_loops():
    """[camera.markerless] reaches the tracker: asking every section for as many points as a
    frame draws in all trusts none (held, and why, with the configured figure)."""
    cfg = load_config(ROOT / "static" / "scenarios" / "markerless_two_sections.toml",
                      need_reference=True)
    cfg.run = dataclasses.replace(cfg.run, duration_s=0.5)
    cfg.camera.markerless = dataclasses.replace(cfg.camera.markerless, min_points=800)
    result = run_experiment(cfg)
    assert not any(r.visible.any() for r in result.records)
    assert not any(r.commanded for r in result.records)
    message = result.records[-1].message
    assert "section 1 (has" in message and "(fewer than 800)" in message, message
