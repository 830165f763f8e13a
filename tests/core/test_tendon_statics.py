"""The slack-aware statics of inextensible sections against independent computations: the
energy's gradient by central differences (zero at the minimiser), scipy's minimiser of the same
energy, the moment balance by hand, and the limits a reader can check on paper."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

from core.tendon_routing import ROUTINGS, TendonRouting, evenly_spaced_angles_rad
from core.tendon_statics import bend_of_lengths, bending_columns, energy

pytestmark = pytest.mark.sim_clock


@st.composite
def problems(draw):
    """A robot (routing, section lengths, stiffnesses) and one row of tendon lengths: each
    tendon pulled from -2 mm (paid out: slack) to 4 mm from the straight robot's path."""
    n = draw(st.integers(1, 3))
    tendons = draw(st.sampled_from([3, 4]))
    turns = draw(st.lists(st.floats(-1.0, 1.0), min_size=n, max_size=n))
    radii = draw(st.lists(st.floats(0.003, 0.02), min_size=n, max_size=n))
    routing = TendonRouting(tuple(radii), tuple(evenly_spaced_angles_rad(tendons) + t
                                                for t in turns),
                            draw(st.sampled_from(ROUTINGS)))
    lengths = np.array(draw(st.lists(st.floats(0.03, 0.2), min_size=n, max_size=n)))
    bending = np.array(draw(st.lists(st.floats(0.01, 1.0), min_size=n, max_size=n)))
    ratio = draw(st.floats(0.3, 3000.0))
    tendon = ratio * bending[0] / radii[0] ** 2                 # k d^2 / K from 0.3 to 3000
    pulls = np.array(draw(st.lists(st.floats(-0.002, 0.004), min_size=n * tendons,
                                   max_size=n * tendons)))
    straight = bending_columns(routing)[1] @ lengths
    return routing, lengths, bending, tendon, straight - pulls


def gradient_by_differences(routing, lengths, tendon_lengths, bending, tendon, w, h=1e-7):
    def e(x):
        return float(energy(routing, lengths, tendon_lengths, bending, tendon,
                            x.reshape(-1, 2)))
    g = np.zeros(w.size)
    for i in range(w.size):
        step = np.zeros(w.size)
        step[i] = h
        g[i] = (e(w + step) - e(w - step)) / (2 * h)
    return g


@settings(max_examples=80, deadline=None)
@given(problems())
def test_the_bend_is_where_the_energy_is_least_and_slack_tendons_pull_nothing(problem):
    routing, lengths, bending, tendon, tendon_lengths = problem
    q, tension = bend_of_lengths(routing, lengths, tendon_lengths, bending, tendon)
    np.testing.assert_array_equal(q[:, 0], lengths)             # inextensible
    w = q[:, 1:].ravel()
    # Zero gradient, by central differences of the energy (E is C1: its stretch term is a
    # squared hinge, whose kink costs the difference up to h times the curvature there); the
    # scale is the forces' (K w and tau d).
    a, s = bending_columns(routing)
    h = 1e-7
    g = gradient_by_differences(routing, lengths, tendon_lengths, bending, tendon, w, h)
    scale = 1e-9 + np.max(np.abs(np.repeat(bending, 2) * w))
    curvature = np.max(bending) + tendon * np.sum(a ** 2)
    assert np.max(np.abs(g)) <= 1e-5 * scale + h * curvature, g
    # A tendon longer than its path carries nothing; a taut one pulls (tension >= 0).
    path = s @ lengths + a @ w
    assert np.all(tension >= 0)
    assert np.all(tension[path < tendon_lengths - 1e-12] == 0)
    # (the paths differ from the module's in their last digits: lengths of 0.1 m, stretches of
    # um, times k)
    np.testing.assert_allclose(tension, tendon * np.maximum(0, path - tendon_lengths),
                               rtol=1e-9, atol=tendon * 1e-14)


@settings(max_examples=20, deadline=None)
@given(problems())
def test_scipys_minimiser_finds_the_same_bend(problem):
    routing, lengths, bending, tendon, tendon_lengths = problem
    q, _ = bend_of_lengths(routing, lengths, tendon_lengths, bending, tendon)
    w = q[:, 1:].ravel()

    def e(x):
        return float(energy(routing, lengths, tendon_lengths, bending, tendon, x.reshape(-1, 2)))

    other = minimize(e, np.zeros(w.size), method="BFGS", options={"gtol": 1e-14})
    assert e(w) <= other.fun + 1e-12 * (1 + abs(other.fun))
    # E is strongly convex, by min K at least: what scipy's point gives away in energy bounds
    # how far it is from the minimiser (BFGS stops short on a stiff tendon's valley).
    gap = max(0.0, other.fun - e(w)) + 1e-15 * (1 + abs(other.fun))     # E's own rounding
    assert np.sum((other.x - w) ** 2) <= 2 * gap / np.min(bending) * (1 + 1e-6) + 1e-20


def test_pulling_a_sections_tendons_together_bends_nothing_and_stretches_them():
    routing = TendonRouting.uniform(1, 0.005, 3)
    lengths = np.array([0.08])
    straight = bending_columns(routing)[1] @ lengths
    q, tension = bend_of_lengths(routing, lengths, straight - 0.001, [0.05], 1e4)
    np.testing.assert_allclose(q[0], [0.08, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(tension, 10.0)                   # 1 mm at 1e4 N/m each
    # Paid out together, they go slack: nothing pulls, nothing bends.
    q, tension = bend_of_lengths(routing, lengths, straight + 0.001, [0.05], 1e4)
    np.testing.assert_array_equal(tension, 0.0)
    np.testing.assert_array_equal(q[0, 1:], 0.0)


def test_one_tendon_pulled_bends_the_section_toward_it_by_the_pull_over_its_radius():
    """A stiff tendon pulled by p, the others slack: the section bends toward it by theta
    with K theta = tau d and tau = k (p - d theta), so theta = p/d / (1 + K / (k d^2))."""
    d, psi, p, stiff = 0.005, np.deg2rad(210.0), 0.002, 0.05
    routing = TendonRouting.uniform(1, d, 3)
    lengths = np.array([0.1])
    # The second tendon (at 210 deg) pulled by p, the others paid out 3 mm: slack.
    pulled = bending_columns(routing)[1] @ lengths + np.array([0.003, -p, 0.003])
    for k in (1e3, 1e5, 1e7):
        q, tension = bend_of_lengths(routing, lengths, pulled, [stiff], k)
        theta = p / d / (1 + stiff / (k * d * d))
        np.testing.assert_allclose(q[0, 1:], theta * np.array([np.cos(psi), np.sin(psi)]),
                                   rtol=1e-12)
        np.testing.assert_allclose(tension, [0.0, stiff * theta / d, 0.0], rtol=1e-12)


def test_a_tendon_routed_from_the_base_bends_every_section_it_passes_through():
    """A distal tendon's tension is a moment tau d in each section below: each bends by
    tau d / K_k, toward it (the sections couple); its own section's tendons alone bend it."""
    d = 0.004
    routing = TendonRouting.uniform(3, d, 3, "from_base")
    lengths = np.array([0.06, 0.06, 0.06])
    bending = np.array([0.04, 0.02, 0.01])
    rows = bending_columns(routing)[1]
    tendon_lengths = rows @ lengths + 0.003                     # every tendon slack ...
    tendon_lengths[7] = rows[7] @ lengths - 0.002               # ... but the third's second
    q, tension = bend_of_lengths(routing, lengths, tendon_lengths, bending, 1e4)
    tau = tension[7]
    assert tau > 0 and np.count_nonzero(tension) == 1
    psi = evenly_spaced_angles_rad(3)[1]
    for k in range(3):
        np.testing.assert_allclose(q[k, 1:], tau * d / bending[k]
                                   * np.array([np.cos(psi), np.sin(psi)]), rtol=1e-12)


def test_rows_are_solved_together_as_one_by_one():
    rng = np.random.default_rng(3)
    routing = TendonRouting.uniform(2, 0.006, 4, "from_base")
    lengths = np.array([0.07, 0.05])
    straight = bending_columns(routing)[1] @ lengths
    many = straight - rng.uniform(-0.002, 0.004, (5, 4, 8))
    q, tension = bend_of_lengths(routing, lengths, many, [0.03, 0.02], 3e4)
    assert q.shape == (5, 4, 2, 3) and tension.shape == (5, 4, 8)
    one, t_one = bend_of_lengths(routing, lengths, many[2, 1], [0.03, 0.02], 3e4)
    np.testing.assert_allclose(q[2, 1], one, atol=1e-15)
    np.testing.assert_allclose(tension[2, 1], t_one, atol=1e-12)
    with pytest.raises(ValueError, match="stiffnesses"):
        bend_of_lengths(routing, lengths, many, [0.03, 0.0], 3e4)
