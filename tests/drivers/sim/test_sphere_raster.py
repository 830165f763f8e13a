"""The simulated camera's sphere raster against a second computation: every pixel's nearest
ray-sphere hit, in float64, over all spheres at once."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.sim.sphere_raster import nearest_sphere_hits, shade_sphere_hits

pytestmark = pytest.mark.sim_clock

W, H, F = 64, 48, 60.0


def rays():
    x = ((np.arange(W) - W / 2) / F).astype(np.float32)
    y = ((np.arange(H) - H / 2) / F).astype(np.float32)
    a = (1.0 + x[None, :] ** 2 + y[:, None] ** 2).astype(np.float32)
    return x, y, a, (1.0 / a).astype(np.float32)


def every_hit(centres, radii):
    """(H, W, M) float64: where each pixel's ray first meets each sphere (Z), inf for a miss;
    and (H, W, M) the discriminant over a r^2, its value through the centre (how far from
    grazing the ray is: 1 through the centre, 0 grazing)."""
    x, y, _, _ = rays()
    d = np.stack(np.broadcast_arrays(x[None, :].astype(float), y[:, None].astype(float), 1.0),
                 -1)                                              # (H, W, 3), z = 1
    a = np.sum(d * d, -1)[..., None]
    b = d @ centres.T.astype(float)                               # (H, W, M)
    disc = b * b - a * (np.sum(centres.astype(float) ** 2, 1) - radii ** 2)
    with np.errstate(invalid="ignore"):
        return np.where(disc >= 0, (b - np.sqrt(disc)) / a, np.inf), disc / (a * radii ** 2)


spheres = st.lists(st.tuples(st.floats(-0.3, 0.3), st.floats(-0.25, 0.25), st.floats(0.5, 1.5),
                             st.floats(0.01, 0.12)), min_size=1, max_size=8)


@settings(max_examples=60, deadline=None)
@given(spheres)
def test_each_pixel_gets_the_nearest_hit_of_every_sphere_in_perspective(rows):
    rows = np.array(rows)
    centres, radii = rows[:, :3].astype(np.float32), rows[:, 3]
    x, y, a, inv_a = rays()
    depth = np.full((H, W), 10.0, np.float32)
    winner = np.full((H, W), -1, np.int32)
    full = np.zeros(len(rows), int)
    nearest_sphere_hits(x, y, a, inv_a, centres, radii, np.arange(len(rows)), full,
                        full + W, full, full + H, depth, winner, 0, 0)
    hits, grazing = every_hit(centres, radii)
    z = hits.min(-1)
    hit = np.isfinite(z)
    # A ray that grazes a sphere (its discriminant within float32's rounding of 0) may fall
    # either way: the rest must agree, and their depths within float32's precision.
    clear_edge = np.all(np.abs(grazing) > 1e-2, -1)
    assert np.array_equal((winner >= 0)[clear_edge], hit[clear_edge])
    sure = hit & clear_edge
    assert hit.sum() < 20 or sure.sum() > hit.sum() / 2
    np.testing.assert_allclose(depth[sure], z[sure], rtol=1e-4)
    # The winner is the nearest sphere, but where two are within float32's rounding of a tie.
    second = np.partition(hits, 1, -1)[..., 1] if len(rows) > 1 else np.full(z.shape, np.inf)
    with np.errstate(invalid="ignore"):          # inf - inf where no second sphere is hit
        clear = sure & (second - z > 1e-4 * z)
    assert np.array_equal(winner[clear], hits.argmin(-1)[clear])


def test_a_sphere_is_drawn_only_inside_its_box_and_nearer_than_what_is_there():
    x, y, a, inv_a = rays()
    depth = np.full((H, W), 10.0, np.float32)
    depth[:, : W // 2] = 0.2                   # a wall in front of the left half
    winner = np.full((H, W), -1, np.int32)
    centres = np.array([[0.0, 0.0, 1.0]], np.float32)
    nearest_sphere_hits(x, y, a, inv_a, centres, np.array([0.2]), np.array([0]),
                        np.array([10]), np.array([50]), np.array([5]), np.array([40]), depth,
                        winner, 0, 0)
    drawn = winner >= 0
    assert drawn.any() and not drawn[:, : W // 2].any()      # behind the wall: not drawn
    assert not drawn[:5].any() and not drawn[40:].any() and not drawn[:, 50:].any()


def test_the_shade_is_lambert_on_the_winning_spheres_normal():
    x, y, a, inv_a = rays()
    depth = np.full((H, W), 10.0, np.float32)
    winner = np.full((H, W), -1, np.int32)
    centres = np.array([[0.0, 0.0, 1.0]], np.float32)
    radii = np.array([0.3])
    nearest_sphere_hits(x, y, a, inv_a, centres, radii, np.array([0]), np.array([0]),
                        np.array([W]), np.array([0]), np.array([H]), depth, winner, 0, 0)
    color = np.zeros((H, W, 3), np.uint8)
    light = np.array([0.0, 0.0, -1.0], np.float32)            # from the camera
    shade_sphere_hits(x, y, depth, winner, 0, 0, centres, radii, np.array([0.5], np.float32),
                      light, np.array([200.0, 100.0, 50.0], np.float32), color)
    v, u = np.nonzero(winner >= 0)
    z = depth[v, u].astype(float)
    normal = (np.stack([x[u] * z, y[v] * z, z], 1) - centres[0]) / radii[0]
    expected = (0.35 + 0.65 * np.clip(normal @ light, 0, 1)) * 0.5
    np.testing.assert_allclose(color[v, u, 0], np.floor(expected * 200), atol=1)
    assert np.all(color[winner < 0] == 0)
