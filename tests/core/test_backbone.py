"""Backbones: what every plant hands the renderer."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.backbone import Backbone, pcc_backbone
from core.pcc import chain_transforms, frames_along_backbone

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock

bends = st.lists(st.tuples(st.floats(0.08, 0.2), st.floats(-1.5, 1.5), st.floats(-1.5, 1.5)),
                 min_size=1, max_size=3).map(np.array)


@settings(max_examples=40, deadline=None)
@given(bends, st.floats(0.002, 0.03))
def test_pcc_backbone_samples_the_arcs_finely_enough(q, spacing):
    bb = pcc_backbone(q, spacing)
    np.testing.assert_allclose(bb.tip_poses, chain_transforms(q), atol=1e-12)
    samples = (len(bb.points_m) - 1) // len(q)
    np.testing.assert_allclose(bb.points_m, frames_along_backbone(q, samples)[:, :3, 3])
    # A chord is never longer than its arc: the spacing holds.
    assert np.max(np.diff(bb.arc_length_m())) <= spacing + 1e-12 or samples == 4


@settings(max_examples=40, deadline=None)
@given(bends, st.floats(0.002, 0.03))
def test_resampling_keeps_the_curve_and_its_ends(q, spacing):
    coarse = Backbone(pcc_backbone(q, 0.05).points_m, chain_transforms(q))
    fine = coarse.resampled(spacing)
    assert np.max(np.diff(fine.arc_length_m())) <= spacing + 1e-12
    np.testing.assert_allclose(fine.points_m[[0, -1]], coarse.points_m[[0, -1]], atol=1e-12)
    assert fine.arc_length_m()[-1] <= coarse.arc_length_m()[-1] + 1e-12   # chords cut corners
    # Every new point lies on a segment of the old polyline (distance to it ~ 0).
    a, b = coarse.points_m[:-1], coarse.points_m[1:]
    ab = b - a
    t = np.clip(np.einsum("mij,ij->mi", fine.points_m[:, None] - a, ab)
                / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-30), 0, 1)
    dist = np.linalg.norm(fine.points_m[:, None] - (a + t[..., None] * ab), axis=2).min(axis=1)
    assert np.max(dist) < 1e-9
    assert coarse.resampled(1.0) is coarse
