"""core.markerless_fit: a backbone rendered from sampled arcs, with no markers drawn and the
simulated camera's depth noise, is fitted back from a prior that bends 10 % too much (the
motors' lengths through an eyelet radius 10 % off)."""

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


def fitted_errors_mm(scenario: str, count: int, seed: int = 0):
    """(prior's, fit's) mean backbone distance to the truth (mm), one a reference."""
    model = model_from_config(load_config(SCENARIOS / scenario))
    radius = float(model.body_radius_m[0])
    renderer = SceneRenderer(model.intrinsics, model.cam_T_base, model.sections,
                             RenderParams(body_radius_m=radius, draw_markers=False, seed=1))
    rng = np.random.default_rng(seed)
    space = ReferenceSpace(model)
    out = []
    for _ in range(count):
        _, truth = sample_reference(rng, space)
        _, depth = renderer.render(truth)
        prior = truth.copy()
        prior[:, 1:] *= 1.1
        points, mask = body_points(depth * 0.001, prior, model.intrinsics, model.cam_T_base,
                                   radius)
        fit = fit_arcs(points, mask, prior, prior, model.intrinsics, model.cam_T_base, radius)
        true_backbone = backbone_points(truth, 20)
        out.append([mean_backbone_distance_m(backbone_points(q, 20), true_backbone) * 1e3
                    for q in (prior, fit.bend)])
    return np.array(out)


@pytest.mark.parametrize("scenario, bound_mm", [("two_sections.toml", 1.5),
                                                ("three_sections.toml", 2.5)])
def test_the_fitted_backbone_is_within_issue_22s_bound_of_the_true_one(scenario, bound_mm):
    """Mean over sampled references at rest of the mean backbone distance: at most 1.5 mm (2
    sections) and 2.5 mm (3), issue 22's figures; and the fit is nearer the truth than the
    prior it started from, on the whole."""
    errors = fitted_errors_mm(scenario, 4)
    assert errors[:, 1].mean() <= bound_mm, errors
    assert errors[:, 1].mean() < errors[:, 0].mean(), errors


def test_without_the_silhouette_a_prior_too_long_stays_too_long():
    """The surface term alone holds every point on a tube that runs on past the body's end;
    the silhouette is what pulls the tip back."""
    import dataclasses

    from core.markerless_fit import MarkerlessSettings

    model = model_from_config(load_config(SCENARIOS / "two_sections.toml"))
    radius = float(model.body_radius_m[0])
    renderer = SceneRenderer(model.intrinsics, model.cam_T_base, 2,
                             RenderParams(body_radius_m=radius, draw_markers=False, seed=1))
    _, truth = sample_reference(np.random.default_rng(7), ReferenceSpace(model))
    _, depth = renderer.render(truth)
    long = truth.copy()
    long[-1] *= 1.25                     # the last section a quarter too long, bent alike
    errors = []
    for weight in (0.0, MarkerlessSettings().silhouette_weight):
        settings = dataclasses.replace(MarkerlessSettings(), silhouette_weight=weight,
                                       prior_weight=0.0)
        points, mask = body_points(depth * 0.001, truth, model.intrinsics, model.cam_T_base,
                                   radius, settings)
        fit = fit_arcs(points, mask, long, long, model.intrinsics, model.cam_T_base, radius,
                       settings)
        tips = backbone_points(fit.bend, 20)[-1], backbone_points(truth, 20)[-1]
        errors.append(np.linalg.norm(tips[0] - tips[1]) * 1e3)
    # Measured: 100.4 mm without, 1.0 mm with.
    assert errors[1] < 0.5 * errors[0], errors
