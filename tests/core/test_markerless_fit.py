"""core.markerless_fit: a backbone rendered from sampled arcs, with no markers drawn and the
simulated camera's depth noise, is fitted back from a prior that bends 10 % too much (the
motors' lengths through an eyelet radius 10 % off) and whose sections are 1.5 mm (1 sigma) off
in length."""

from pathlib import Path

import numpy as np
import pytest

from app.config import load_config
from app.config.robot_model import model_from_config
from core.backbone_error import mean_backbone_distance_m
from core.markerless_fit import body_points, fit_arcs
from core.pcc import backbone_points
from core.reference_sampler import ReferenceSpace, sample_reference
from drivers.sim.render import RenderParams, SceneRenderer

SCENARIOS = Path(__file__).resolve().parents[2] / "static" / "scenarios"

# Nothing here depends on the wall clock: the suite runs it beside the timed tests.
pytestmark = pytest.mark.sim_clock


def fitted_errors_mm(scenario: str, count: int, seed: int = 0, flying: float = 0.0):
    """(prior's, fit's) mean backbone distance to the truth (mm), one a reference. flying: the
    depth's flying pixels (RenderParams.depth_flying_pixels)."""
    model = model_from_config(load_config(SCENARIOS / scenario))
    radius = float(model.body_radius_m[0])
    renderer = SceneRenderer(model.intrinsics, model.cam_T_base, model.sections,
                             RenderParams(body_radius_m=radius, draw_markers=False, seed=1,
                                          depth_flying_pixels=flying))
    rng = np.random.default_rng(seed)
    space = ReferenceSpace(model)
    out = []
    for _ in range(count):
        _, truth = sample_reference(rng, space)
        _, depth = renderer.render(truth)
        prior = truth.copy()
        prior[:, 1:] *= 1.1
        prior[:, 0] += rng.normal(0.0, 0.0015, len(prior))     # a section's length, 1.5 mm off
        points = body_points(depth * 0.001, prior, model.intrinsics, model.cam_T_base, radius)
        fit = fit_arcs(points, prior, prior, radius)
        true_backbone = backbone_points(truth, 20)
        out.append([mean_backbone_distance_m(backbone_points(q, 20), true_backbone) * 1e3
                    for q in (prior, fit.bend)])
    return np.array(out)


@pytest.mark.parametrize("scenario, bound_mm, flying", [("two_sections.toml", 1.5, 0.0),
                                                        ("three_sections.toml", 2.5, 0.0),
                                                        ("three_sections.toml", 2.5, 1.0)])
def test_the_fitted_backbone_is_within_issue_22s_bound_of_the_true_one(scenario, bound_mm,
                                                                       flying):
    """Mean over sampled references at rest of the mean backbone distance: at most 1.5 mm (2
    sections) and 2.5 mm (3), issue 22's figures; and the fit is nearer the truth than the
    prior it started from, on the whole. Also with a flying pixel at every depth edge pixel
    left with a depth (a stereo camera's, between the body and what is behind it)."""
    errors = fitted_errors_mm(scenario, 4, flying=flying)
    assert errors[:, 1].mean() <= bound_mm, errors
    assert errors[:, 1].mean() < errors[:, 0].mean(), errors


def test_a_frame_without_depth_gives_no_points_and_the_fit_says_so():
    """Every pixel a hole (a depth stream that stopped): nothing to fit, and a clear error
    rather than arcs made up from the prior."""
    model = model_from_config(load_config(SCENARIOS / "two_sections.toml"))
    radius = float(model.body_radius_m[0])
    _, truth = sample_reference(np.random.default_rng(3), ReferenceSpace(model))
    points = body_points(np.zeros((720, 1280)), truth, model.intrinsics, model.cam_T_base, radius)
    assert len(points) == 0
    with pytest.raises(ValueError, match="no body points"):
        fit_arcs(points, truth, truth, radius)


@pytest.mark.parametrize("tilt_deg", [0.0, 80.0])
def test_a_cup_held_by_the_gripper_is_left_out_of_the_body(tilt_deg):
    """A cup the gripper holds (30 mm past the tip, 30 mm wide: inside the 3 cm gate) and the
    gripper's jaws are not the robot: the fit holds the bound with them in view, where taking
    their points (no cut past the end cap) pulls the last section long. tilt_deg: the end
    effector turned as when pouring."""
    from core.markerless_fit import MarkerlessSettings
    from core.pcc import bend_from_arc, chain_transforms
    from drivers.sim.objects import Cup, TaskObjects, WorldParams

    model = model_from_config(load_config(SCENARIOS / "two_sections.toml"))
    radius = float(model.body_radius_m[0])
    truth = np.array([bend_from_arc(0.15, 3.0, 0.0),
                      bend_from_arc(0.14, np.radians(tilt_deg) / 0.14 + 1.0, 0.0)])
    tip = chain_transforms(truth)[-1]
    objects = TaskObjects(WorldParams(), cups=[Cup("cup", np.zeros(3), 0.03, 0.026, 0.05)])
    objects.set_gripper_pose(tip)
    cup = objects.cups[0]
    cup.up_m = -tip[:3, 2]
    cup.position_m = objects.gripper_point() - cup.up_m * cup.height_m   # its rim in the jaws
    assert objects.grip(True) == "grasped cup"
    objects.step(tip, 0.0)
    renderer = SceneRenderer(model.intrinsics, model.cam_T_base, model.sections,
                             RenderParams(body_radius_m=radius, draw_markers=False, seed=1))
    _, depth = renderer.render(truth, objects)
    prior = truth.copy()
    prior[:, 1:] *= 1.1
    true_backbone = backbone_points(truth, 20)

    def error_mm(settings) -> float:
        points = body_points(depth * 0.001, prior, model.intrinsics, model.cam_T_base, radius,
                             settings)
        fit = fit_arcs(points, prior, prior, radius, settings)
        return mean_backbone_distance_m(backbone_points(fit.bend, 20), true_backbone) * 1e3

    held_out, taken = error_mm(MarkerlessSettings()), error_mm(MarkerlessSettings(
        tip_margin_m=1.0))
    assert held_out <= 1.5, (held_out, taken)
    assert taken > 2 * held_out, (held_out, taken)


def test_a_robot_curled_back_past_its_tip_keeps_the_points_of_its_body():
    """Three sections curled about 290 deg: the first lies past the tip's plane, far from the
    tip, and is still the body (only what is nearest the end effector and off its cap is held
    out): every point a cut-free gate takes is taken."""
    from core.markerless_fit import MarkerlessSettings
    from core.pcc import bend_from_arc, chain_transforms

    model = model_from_config(load_config(SCENARIOS / "three_sections.toml"))
    radius = float(model.body_radius_m[0])
    truth = np.array([bend_from_arc(0.17, 9.0, 0.0)] * 3)
    renderer = SceneRenderer(model.intrinsics, model.cam_T_base, model.sections,
                             RenderParams(body_radius_m=radius, draw_markers=False, seed=1))
    _, depth = renderer.render(truth)

    def points(settings):
        return body_points(depth * 0.001, truth, model.intrinsics, model.cam_T_base, radius,
                           settings, rng=np.random.default_rng(0))

    kept, uncut = points(MarkerlessSettings()), points(MarkerlessSettings(tip_margin_m=1.0))
    tip = chain_transforms(truth)[-1]
    past = (uncut - tip[:3, 3]) @ tip[:3, 2] > 0
    far = np.linalg.norm(uncut - tip[:3, 3], axis=1) > radius + 0.003
    assert np.sum(past & far) > 50, np.sum(past & far)      # the case is met
    assert len(kept) == len(uncut)


def test_sections_of_fixed_length_are_fitted_at_their_lengths():
    """The NiTi robot (5.5 mm disks at 0.42 m, sections of fixed length): its bends fitted from
    the depth of a rendered body, each section held at its length; from a prior that bends
    10 % too much the backbone comes back within a millimetre, nearer the truth on the whole."""
    model = model_from_config(load_config(SCENARIOS / "niti_three_sections.toml"))
    radius = float(model.body_radius_m[0])
    renderer = SceneRenderer(model.intrinsics, model.cam_T_base, model.sections,
                             RenderParams(body_radius_m=radius, draw_markers=False, seed=1))
    rng = np.random.default_rng(3)
    space = ReferenceSpace(model)
    errors = []
    for _ in range(4):
        _, truth = sample_reference(rng, space)
        _, depth = renderer.render(truth)
        prior = truth.copy()
        prior[:, 1:] *= 1.1
        points = body_points(depth * 0.001, prior, model.intrinsics, model.cam_T_base, radius)
        fit = fit_arcs(points, prior, prior, radius, fixed_lengths_m=model.fixed_lengths_m)
        np.testing.assert_array_equal(fit.bend[:, 0], model.fixed_lengths_m)
        error = mean_backbone_distance_m(backbone_points(fit.bend, 20),
                                         backbone_points(truth, 20))
        before = mean_backbone_distance_m(backbone_points(prior, 20), backbone_points(truth, 20))
        errors.append((before, error))
    errors = np.array(errors)
    assert errors[:, 1].max() < 1e-3 and errors[:, 1].mean() < errors[:, 0].mean(), errors
