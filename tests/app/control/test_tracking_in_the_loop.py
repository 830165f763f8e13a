"""The control loop's markers, searched in windows, equal full-frame detection on every frame of
the experiments (2 and 3 sections) through rendered images."""

import dataclasses
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.config import load_config
from app.config.robot_model import model_from_config
from app.runs.experiment import run_experiment
from core.perception import detect_markers, make_detector

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock

ROOT = Path(__file__).resolve().parents[3]


@pytest.mark.parametrize("scenario", ["two_sections.toml", "three_sections.toml"])
def test_windowed_markers_equal_full_frame_on_every_frame(scenario):
    cfg = load_config(ROOT / "static" / "scenarios" / scenario, need_reference=True)
    cfg.run = dataclasses.replace(cfg.run, duration_s=10.0)
    model = model_from_config(cfg)
    result = run_experiment(cfg, keep_images=True)
    detector = make_detector()
    windowed = 0
    for rec in result.records:
        corners, ids = detect_markers(cv2.cvtColor(rec.color_bgr, cv2.COLOR_BGR2GRAY), detector)
        full = np.full((model.sections, 4, 2), np.nan)
        for c, i in zip(corners, ids, strict=True):
            if i < model.sections:
                full[i] = c
        assert np.array_equal(np.isfinite(full), np.isfinite(rec.marker_corners))
        seen = np.isfinite(full)
        assert np.all(np.abs(full[seen] - rec.marker_corners[seen]) <= 0.1)   # px
        windowed += rec.full_frame_search is False
    # Full searches: the first frame, and one in [camera] full_frame_every: the windows work.
    assert windowed >= 0.9 * len(result.records)
    assert result.metrics["converged"]


def test_full_frame_tracking_searches_the_whole_frame_every_cycle():
    from tests.app.control.conftest import make_loop, run

    loop, clock, _, ref = make_loop(track_in_windows=False)
    loop.submit("set_reference", ref)
    loop.submit("start")
    recs = run(loop, clock, 6)
    assert all(r.full_frame_search for r in recs) and all(r.commanded for r in recs[1:])
    loop, clock, _, ref = make_loop()
    loop.submit("set_reference", ref)
    loop.submit("start")
    assert [r.full_frame_search for r in run(loop, clock, 6)] == [True] + [False] * 5
