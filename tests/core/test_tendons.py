import numpy as np
import pytest
from hypothesis import given

from core.pcc import bend_from_arc
from core.tendons import (
    arc_from_lengths,
    bend_from_lengths,
    lengths_from_arc,
    lengths_from_bend,
)
from tests.conftest import RADIUS, arcs_strategy

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock


@given(arcs_strategy(3, max_theta=2.0))
def test_paper_equation_is_jones_walker_with_tendons_at_90_210_330(arcs):
    s, kappa, phi = arcs.T
    psi = np.deg2rad([90, 210, 330])
    expected = s[:, None] * (1 - kappa[:, None] * RADIUS * np.cos(phi[:, None] - psi[None, :]))
    np.testing.assert_allclose(lengths_from_arc(s, kappa, phi, RADIUS), expected, atol=1e-14)


@given(arcs_strategy(3, max_theta=2.0))
def test_closed_form_inverse_round_trip(arcs):
    s, kappa, phi = arcs.T
    lengths = lengths_from_arc(s, kappa, phi, RADIUS)
    s2, k2, p2 = arc_from_lengths(lengths, RADIUS)
    np.testing.assert_allclose(s2, s, atol=1e-12)
    # The paper's inverse takes sqrt of a difference of squares, so near straight it keeps only
    # ~1e-7 rad of the bending angle (the linear map below is exact; the code uses that one).
    np.testing.assert_allclose(k2 * s2, kappa * s, atol=5e-7)
    bent = kappa * s > 1e-6
    np.testing.assert_allclose(np.exp(1j * p2[bent]), np.exp(1j * phi[bent]), atol=1e-6)
    # Straight sections: lengths equal, the inverse is straight.
    straight = lengths_from_arc(s, 0 * kappa, phi, RADIUS)
    np.testing.assert_allclose(arc_from_lengths(straight, RADIUS)[1] * s, 0.0, atol=5e-7)
    np.testing.assert_allclose(bend_from_lengths(straight, RADIUS)[:, 1:], 0.0, atol=1e-13)


@given(arcs_strategy(3, max_theta=2.0))
def test_linear_bend_map_matches_closed_form(arcs):
    s, kappa, phi = arcs.T
    lengths = lengths_from_arc(s, kappa, phi, RADIUS)
    q = bend_from_lengths(lengths, RADIUS)
    np.testing.assert_allclose(q, bend_from_arc(s, kappa, phi), atol=1e-12)
    np.testing.assert_allclose(lengths_from_bend(q, RADIUS), lengths, atol=1e-14)


def test_mean_length_is_arc_length_and_sign_of_phi():
    lengths = lengths_from_arc(0.15, 5.0, np.deg2rad(90.0), RADIUS)
    assert abs(lengths.mean() - 0.15) < 1e-15
    # Bending towards tendon 1 (at 90 degrees) shortens tendon 1.
    assert lengths[0] < lengths[1] and lengths[0] < lengths[2]
