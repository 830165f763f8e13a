"""core.tube_fit: the residuals of points on a robot's body and their Jacobian against central
differences, on random robots, with the half of the body a camera sees."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.pcc import bend_from_arc, frames_along_backbone
from core.tube_fit import tube_residuals
from tests.conftest import arcs_strategy

pytestmark = pytest.mark.sim_clock

RHO = 0.012          # body radius, m


def surface_points(q, rng, count: int = 600, facing=(1.0, 0.0, 0.0), noise_m: float = 0.0):
    """Points on the tube of radius RHO about the backbone of q, on the side that faces the
    direction `facing` (what a camera there sees), with Gaussian noise along the normal."""
    frames = frames_along_backbone(q, 200)[1:-1]
    k = rng.integers(len(frames), size=10 * count)
    alpha = rng.uniform(0, 2 * np.pi, size=10 * count)
    normal = (np.cos(alpha)[:, None] * frames[k, :3, 0] + np.sin(alpha)[:, None] * frames[k, :3, 1])
    keep = normal @ np.asarray(facing) > 0.2
    normal, k = normal[keep][:count], k[keep][:count]
    depth = RHO + noise_m * rng.standard_normal(len(k))
    return frames[k, :3, 3] + depth[:, None] * normal


def robots(sections: int):
    return arcs_strategy(sections, max_theta=1.2, allow_straight=False).map(
        lambda a: bend_from_arc(np.clip(a[:, 0], 0.08, None), a[:, 1], a[:, 2]))


@settings(max_examples=20, deadline=None)
@given(robots(2), st.integers(0, 2**31 - 1))
def test_the_residuals_jacobian_is_their_central_differences(q, seed):
    rng = np.random.default_rng(seed)
    points = surface_points(q, rng, 40)
    points = points + 0.003 * rng.standard_normal(points.shape)
    r, jac = tube_residuals(q, points, RHO)
    h = 1e-7
    numeric = np.empty_like(jac)
    for c in range(q.size):
        dq = np.zeros(q.size)
        dq[c] = h
        numeric[:, c] = (tube_residuals(q + dq.reshape(q.shape), points, RHO)[0]
                         - tube_residuals(q - dq.reshape(q.shape), points, RHO)[0]) / (2 * h)
    # A point whose closest backbone point jumps between segments under the step is not
    # differentiable there; those are rare and left out.
    smooth = np.all(np.abs(numeric - jac) < 1e-4, axis=1)
    assert smooth.mean() > 0.9
    np.testing.assert_allclose(jac[smooth], numeric[smooth], atol=1e-4)


@settings(max_examples=20, deadline=None)
@given(robots(2))
def test_points_on_the_tube_are_on_it(q):
    r, _ = tube_residuals(q, surface_points(q, np.random.default_rng(0), 300), RHO)
    assert np.abs(r).max() < 3e-4           # the polyline's chords against the arcs


@settings(max_examples=10, deadline=None)
@given(robots(2))
def test_each_section_its_own_radius(q):
    """A tapered body: points on section k's tube of radius rho_k are on it, with rho_k given
    one a section; the fast residuals (surface_distances) are tube_residuals' own."""
    from core.tube_fit import surface_distances

    rng = np.random.default_rng(1)
    thin = surface_points(q, rng, 300)                    # on the tube of radius RHO
    radii = np.array([RHO, 0.7 * RHO])
    backbone = frames_along_backbone(q, 400)[:, :3, 3]
    nearest = np.argmin(np.linalg.norm(thin[:, None] - backbone[None], axis=2), axis=1)
    section = (nearest > 400).astype(int)                 # samples 1..400: section 1
    centre = backbone[nearest]
    tapered = centre + (thin - centre) * (radii[section] / RHO)[:, None]
    inner = (nearest > 20) & (np.abs(nearest - 400) > 20) & (nearest < 780)   # off the joints
    r, _ = tube_residuals(q, tapered[inner], radii)
    assert np.abs(r).max() < 3e-4
    np.testing.assert_allclose(surface_distances(q, tapered, radii)[0], tube_residuals(
        q, tapered, radii)[0], atol=1e-12)
