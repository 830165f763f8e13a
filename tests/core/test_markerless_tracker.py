"""core.markerless_tracker on the simulated camera with no markers drawn: every section trusted
on rendered references, through a cable across the body; a section that leaves the image, and a
fit on the wrong side of a bend (a mirrored solution), are said, not trusted."""

from pathlib import Path

import numpy as np
import pytest

from app.config import load_config
from app.config.robot_model import model_from_config
from core.backbone_error import mean_backbone_distance_m
from core.markerless_tracker import MarkerlessTracker
from core.pcc import backbone_points, tip_positions
from core.reference_sampler import ReferenceSpace, sample_reference
from drivers.sim.render import RenderParams, SceneRenderer

pytestmark = pytest.mark.sim_clock

ROOT = Path(__file__).resolve().parents[2]
BOUND_MM = {2: 1.5, 3: 2.5}          # issue 22: the mean backbone error at rest


def setup(scenario: str, **params):
    model = model_from_config(load_config(ROOT / "static" / "scenarios" / scenario))
    renderer = SceneRenderer(model.intrinsics, model.cam_T_base, model.sections, RenderParams(
        body_radius_m=float(model.body_radius_m[0]), draw_markers=False, seed=4, **params))
    return model, renderer


def backbone_error_mm(a, b) -> float:
    return mean_backbone_distance_m(backbone_points(a, 20), backbone_points(b, 20)) * 1e3


@pytest.mark.parametrize("scenario", ["two_sections.toml", "three_sections.toml"])
@pytest.mark.parametrize("cable", [False, True])
def test_every_section_is_trusted_and_within_the_bound(scenario, cable):
    model, renderer = setup(scenario, body_occlusion_rate=1.0 if cable else 0.0)
    rng = np.random.default_rng(5)
    for _ in range(4):
        lengths, truth = sample_reference(rng, ReferenceSpace(model))
        _, depth = renderer.render(truth)
        obs = MarkerlessTracker(model).observe(depth, 0.001, lengths)
        assert np.all(obs.trusted), obs.summary()
        assert backbone_error_mm(obs.bend, truth) <= BOUND_MM[model.sections]
        assert np.all(np.isfinite(obs.features))


def test_a_frame_without_depth_trusts_no_section_and_says_why():
    model, renderer = setup("two_sections.toml")
    _, depth = renderer.render(model.retracted_bend())
    obs = MarkerlessTracker(model).observe(np.zeros_like(depth), 0.001,
                                           model.retracted_lengths())
    assert not np.any(obs.trusted) and np.all(np.isnan(obs.features))
    assert "section 1 has no depth points" in obs.summary()
    lengths = model.retracted_lengths().copy()
    lengths[1, 2] = np.nan                    # a servo whose position was not read
    obs = MarkerlessTracker(model).observe(depth, 0.001, lengths)
    assert not np.any(obs.trusted) and "no motor lengths" in obs.summary()


@pytest.mark.parametrize("seen", [0.15, 0.3, 0.5, 0.8])
def test_a_section_leaving_the_image_is_named_or_still_held(seen):
    """The image ends (no depth below a row) with this fraction of the tip section in it: the
    section is either not trusted and named, or trusted and still within 2 mm at its tip;
    with most of it out, not trusted."""
    model, renderer = setup("two_sections.toml")
    truth = model.straight_bend(np.full(2, 0.15))
    truth[1, 1:] = [0.9, 0.0]
    _, depth = renderer.render(truth)
    backbone = backbone_points(truth, 20)
    cam = backbone @ model.cam_T_base[:3, :3].T + model.cam_T_base[:3, 3]
    v = model.intrinsics.fy * cam[:, 1] / cam[:, 2] + model.intrinsics.cy
    assert v[40] > v[20] > v[0]               # the robot hangs down the image
    cropped = depth.copy()
    cropped[int(round(v[20 + int(20 * seen)])):] = 0
    obs = MarkerlessTracker(model).observe(cropped, 0.001, model.lengths_from_bend(truth))
    tips_mm = np.linalg.norm(tip_positions(obs.bend) - tip_positions(truth), axis=1) * 1e3
    assert obs.trusted[0] and tips_mm[0] < 1.5
    if obs.trusted[1]:
        assert tips_mm[1] < 2.0
    else:
        assert obs.summary().startswith("section 2 is seen along")
    assert obs.trusted[1] or seen < 0.5
    assert not obs.trusted[1] or seen > 0.2


def test_a_fit_on_the_wrong_side_of_a_bend_is_caught():
    """The motors' shape (the prior and start) bends a section away from the camera where the
    robot bends it towards the camera: the fit either comes back to the right side or says the
    section is not trusted; it never trusts a section on the wrong side."""
    model, renderer = setup("two_sections.toml")
    camera = np.linalg.inv(model.cam_T_base)[:3, 3]
    towards = camera[:2] / np.linalg.norm(camera[:2])
    caught = 0
    for k in range(2):
        for theta in (0.4, 0.8, 1.2):
            truth = model.straight_bend(np.full(2, 0.2))
            truth[k, 1:] = theta * towards
            mirrored = truth.copy()
            mirrored[k, 1:] = -theta * towards
            _, depth = renderer.render(truth)
            obs = MarkerlessTracker(model).observe(depth, 0.001,
                                                   model.lengths_from_bend(mirrored))
            for j in np.flatnonzero(obs.trusted):
                # A trusted section bends the way the robot does, and its tip is where it is.
                assert obs.bend[j, 1:] @ towards >= truth[j, 1:] @ towards - 0.15, (k, theta, j)
                tip = np.linalg.norm(tip_positions(obs.bend)[j] - tip_positions(truth)[j])
                assert tip < 0.01, (k, theta, j, tip)
            caught += not obs.trusted[k]
    assert caught >= 2       # the setup does make mirrored fits, and they are said


def test_hybrid_markers_anchor_their_tips_and_a_wild_one_is_ignored():
    """Markers drawn: the markers seen anchor their tips (the fit as good as the markers'),
    their plates are left out of the body; a marker 5 cm from where its section should be
    anchors nothing."""
    from core.perception import make_detector, observe

    model = model_from_config(load_config(ROOT / "static" / "scenarios" / "two_sections.toml"))
    renderer = SceneRenderer(model.intrinsics, model.cam_T_base, model.sections, RenderParams(
        body_radius_m=0.025, marker_offset_m=tuple(model.marker_offset_m[0]), seed=4))
    rng = np.random.default_rng(8)
    detector = make_detector()
    for _ in range(3):
        lengths, truth = sample_reference(rng, ReferenceSpace(model))
        color, depth = renderer.render(truth)
        seen = observe(color, depth, 0.001, model.sections, detector, model.intrinsics)
        assert seen.visible.all()
        features = np.where(seen.visible[:, None], seen.features, np.nan)
        markers = (features, model.marker_offset_m, seen.corners)
        obs = MarkerlessTracker(model).observe(depth, 0.001, lengths, markers)
        assert obs.trusted.all(), obs.summary()
        tips_mm = np.linalg.norm(tip_positions(obs.bend) - tip_positions(truth), axis=1) * 1e3
        assert tips_mm.max() < 1.5
        wild = features.copy()
        wild[1, 0] += 0.05 * model.intrinsics.fx / np.exp(wild[1, 2])       # 5 cm sideways
        held = MarkerlessTracker(model).observe(depth, 0.001, lengths,
                                                (wild, model.marker_offset_m, seen.corners))
        assert held.trusted.all(), held.summary()
        error = np.linalg.norm(tip_positions(held.bend) - tip_positions(truth), axis=1)
        assert error[1] < 0.005           # the points', not the wild marker's, 5 cm away


def test_an_anchored_start_puts_each_arc_through_its_marker():
    from core.markerless_tracker import anchored_start
    from core.pcc import feature_points

    rng = np.random.default_rng(3)
    offsets = np.array([[0.0, 0.035, 0.0], [0.01, 0.03, 0.0], [0.0, 0.035, 0.005]])
    for _ in range(20):
        truth = np.column_stack([rng.uniform(0.08, 0.2, 3), rng.uniform(-1.0, 1.0, (3, 2))])
        anchors = feature_points(truth, offsets)
        start = truth + rng.normal(0.0, 0.05, truth.shape)
        np.testing.assert_allclose(anchored_start(start, anchors, offsets), truth, atol=1e-8)
        anchors[1] = np.nan                      # no marker on section 2: its start stays
        out = anchored_start(start, anchors, offsets)
        np.testing.assert_array_equal(out[1], start[1])
        np.testing.assert_allclose(feature_points(out, offsets)[2], anchors[2], atol=1e-8)
