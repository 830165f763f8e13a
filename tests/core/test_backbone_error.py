"""core.backbone_error against a dense sampling of the polyline (a second computation)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.backbone_error import distances_to_polyline, mean_backbone_distance_m
from core.pcc import backbone_points, bend_from_arc
from tests.conftest import arcs_strategy

pytestmark = pytest.mark.sim_clock

coords = st.floats(-0.3, 0.3)
point = st.tuples(coords, coords, coords)


@settings(max_examples=60, deadline=None)
@given(st.lists(point, min_size=2, max_size=6), st.lists(point, min_size=1, max_size=5))
def test_the_distance_to_a_polyline_is_the_nearest_of_its_dense_samples(vertices, points):
    vertices, points = np.array(vertices), np.array(points)
    t = np.linspace(0.0, 1.0, 4001)[:, None]
    dense = np.vstack([a + t * (b - a) for a, b in zip(vertices[:-1], vertices[1:],
                                                        strict=True)])
    brute = np.linalg.norm(points[:, None] - dense[None], axis=2).min(axis=1)
    longest = max(np.linalg.norm(np.diff(vertices, axis=0), axis=1).max(), 1e-9)
    got = distances_to_polyline(points, vertices)
    assert np.all(got <= brute + 1e-12)                  # never farther than a sample
    np.testing.assert_allclose(got, brute, atol=longest / 4000)


@settings(max_examples=30, deadline=None)
@given(arcs_strategy(2, max_theta=1.5))
def test_a_backbone_is_at_no_distance_from_itself_and_at_its_offset_from_a_shifted_copy(arcs):
    q = bend_from_arc(arcs[:, 0], arcs[:, 1], arcs[:, 2])
    fine, coarse = backbone_points(q, 200), backbone_points(q, 16)
    assert mean_backbone_distance_m(coarse, fine) < 2e-4      # the chords' sag only
    shifted = fine + [0.003, 0.0, 0.0]
    assert mean_backbone_distance_m(fine, shifted) <= 0.003 + 1e-12
