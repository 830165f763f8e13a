"""Marker tracking in windows against full-frame detection, on rendered frames of the robot."""

import numpy as np
import pytest

from app.config import load_config
from app.config.robot_model import model_from_config
from core.marker_tracker import MarkerTracker, TrackerSettings
from core.perception import make_detector, observe
from drivers.sim.render import RenderParams, SceneRenderer

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock

CORNER_TOLERANCE_PX = 0.1


@pytest.fixture(scope="module")
def scene():
    cfg = load_config(None)
    model = model_from_config(cfg)
    renderer = SceneRenderer(model.intrinsics, model.cam_T_base, model.sections,
                             RenderParams(seed=3))
    return model, renderer


def lengths(*rows):
    return np.array(rows, float)


def same_as_full_frame(obs, color, depth, model):
    full = observe(color, depth, 0.001, model.sections, make_detector(), model.intrinsics)
    assert obs.visible.tolist() == full.visible.tolist()
    assert np.array_equal(np.isfinite(obs.corners), np.isfinite(full.corners))
    seen = np.isfinite(full.corners)
    assert np.all(np.abs(obs.corners[seen] - full.corners[seen]) <= CORNER_TOLERANCE_PX)
    np.testing.assert_allclose(obs.features[full.visible], full.features[full.visible],
                               atol=1e-3)
    return full


def render(renderer, model, lengths_m):
    return renderer.render(model.bend_from_lengths(lengths_m))


def test_windows_equal_full_frame_along_a_motion(scene):
    model, renderer = scene
    tracker = MarkerTracker(model.sections, TrackerSettings(full_frame_every=30))
    a = lengths([0.10, 0.10, 0.10], [0.10, 0.10, 0.10])
    b = lengths([0.16, 0.11, 0.13], [0.09, 0.14, 0.12])
    path = [a + s * (b - a) for s in np.linspace(0.0, 1.0, 40)]
    windowed = 0
    for k, length in enumerate(path):
        shift = None if k == 0 else (model.features_of_lengths(length)
                                     - model.features_of_lengths(path[k - 1]))[:, :2]
        color, depth = render(renderer, model, length)
        obs, report = tracker.observe(color, depth, 0.001, model.intrinsics, shift)
        same_as_full_frame(obs, color, depth, model)
        assert obs.visible.all()
        windowed += not report.full_frame
        if not report.full_frame:
            # The windows are small: a fraction of the frame each.
            for x0, y0, x1, y1 in report.windows:
                assert (x1 - x0) * (y1 - y0) < 0.05 * color.shape[0] * color.shape[1]
    assert windowed >= len(path) - 3     # the first frame and the periodic full searches


def test_a_marker_that_jumps_is_found_in_the_same_frame(scene):
    model, renderer = scene
    tracker = MarkerTracker(model.sections)
    color, depth = render(renderer, model, lengths([0.10] * 3, [0.10] * 3))
    tracker.observe(color, depth, 0.001, model.intrinsics)
    color, depth = render(renderer, model, lengths([0.10] * 3, [0.16, 0.14, 0.15]))
    obs, report = tracker.observe(color, depth, 0.001, model.intrinsics)
    assert report.full_frame and report.why == "marker 1 not found in its window"
    assert obs.visible.all()
    same_as_full_frame(obs, color, depth, model)


def test_a_marker_that_vanishes_and_comes_back_is_found_the_next_frame(scene):
    model, renderer = scene
    tracker = MarkerTracker(model.sections)
    shape = lengths([0.12, 0.10, 0.11], [0.10, 0.12, 0.11])
    color, depth = render(renderer, model, shape)
    first, _ = tracker.observe(color, depth, 0.001, model.intrinsics)
    assert first.visible.all()
    # Something passes in front of marker 0 for a frame.
    hidden = color.copy()
    x0, y0 = np.floor(np.nanmin(first.corners[0], axis=0)).astype(int) - 5
    x1, y1 = np.ceil(np.nanmax(first.corners[0], axis=0)).astype(int) + 5
    hidden[y0:y1, x0:x1] = 90
    obs, report = tracker.observe(hidden, depth, 0.001, model.intrinsics)
    assert report.full_frame and obs.visible.tolist() == [False, True]
    obs, report = tracker.observe(color, depth, 0.001, model.intrinsics)
    assert report.full_frame and report.why == "marker 0 was not seen last frame"
    assert obs.visible.all()
    same_as_full_frame(obs, color, depth, model)
    obs, report = tracker.observe(color, depth, 0.001, model.intrinsics)
    assert not report.full_frame and obs.visible.all()


def test_a_twin_makes_a_full_search_that_flags_it(scene):
    """A second tag with a robot id: at once when it is in the window, else at the next periodic
    full-frame search."""
    model, renderer = scene
    tracker = MarkerTracker(model.sections, TrackerSettings(margin_px=80.0))
    color, depth = render(renderer, model, lengths([0.12, 0.10, 0.11], [0.10, 0.12, 0.11]))
    first, _ = tracker.observe(color, depth, 0.001, model.intrinsics)
    x0, y0 = np.floor(first.corners[1].min(axis=0)).astype(int) - 4
    x1, y1 = np.ceil(first.corners[1].max(axis=0)).astype(int) + 4
    twin = color.copy()
    twin[y0:y1, x1 + 4:x1 + 4 + (x1 - x0)] = color[y0:y1, x0:x1]   # a copy beside it
    obs, report = tracker.observe(twin, depth, 0.001, model.intrinsics)
    assert report.full_frame and report.why == "marker 1 seen twice in its window"
    assert obs.duplicated.tolist() == [False, True] and not obs.visible[1]

    tracker = MarkerTracker(model.sections, TrackerSettings(full_frame_every=5))
    tracker.observe(color, depth, 0.001, model.intrinsics)
    far = color.copy()
    far[y0 + 200:y1 + 200, x0 + 300:x1 + 300] = color[y0:y1, x0:x1]   # far from its window
    reports = [tracker.observe(far, depth, 0.001, model.intrinsics) for _ in range(5)]
    assert [r.full_frame for _, r in reports] == [False] * 4 + [True]   # 1 frame in 5
    assert reports[-1][0].duplicated.tolist() == [False, True]


def test_periodic_full_frame_search():
    tracker = MarkerTracker(1, TrackerSettings(full_frame_every=1))
    image = np.full((120, 160), 200, np.uint8)
    obs, report = tracker.observe(image, np.zeros((120, 160), np.uint16), 0.001,
                                  _small_intrinsics())
    assert report.full_frame and not obs.visible.any()
    with pytest.raises(ValueError):
        MarkerTracker(1, TrackerSettings(full_frame_every=0))


def _small_intrinsics():
    from core.camera_model import Intrinsics
    return Intrinsics(width=160, height=120, fx=150.0, fy=150.0, cx=80.0, cy=60.0)
