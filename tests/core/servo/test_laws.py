"""The servo laws side by side: every one keeps the limits whatever it is given; each does what
it claims, checked against forward kinematics (the model the laws do not share code with)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.camera_model import Intrinsics, features_from_points, transform_points
from core.pcc import bend_from_arc, feature_points
from core.rotations import make_transform, wxyz_to_matrix
from core.servo.laws import LAWS, BroydenLaw, IntegralLaw, LawContext, make_law
from core.servo.limits import TendonLimits
from core.tendon_routing import TendonRouting
from core.tendons import bend_from_lengths, lengths_from_arc

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock

INTR = Intrinsics()
CAM_T_BASE = make_transform(wxyz_to_matrix([0.7071068, -0.7071068, 0, 0]), [0, -0.25, 0.7])
OFFSET = np.array([0.0, 0.035, 0.0])
RADIUS = 0.02
LIMITS = TendonLimits()
CTX = LawContext(INTR, CAM_T_BASE[:3, :3], TendonRouting.uniform(2, RADIUS), OFFSET, 0.5, LIMITS)


def features_of(lengths):
    pts = transform_points(CAM_T_BASE, feature_points(bend_from_lengths(lengths, RADIUS), OFFSET))
    return features_from_points(pts, INTR)


START = lengths_from_arc(np.array([0.14, 0.12]), np.array([3.0, 4.0]), np.array([0.3, 2.0]),
                         RADIUS)
GOAL = lengths_from_arc(np.array([0.13, 0.13]), np.array([4.0, 2.0]), np.array([0.6, 2.5]),
                        RADIUS)

finite = st.floats(-1e6, 1e6, allow_nan=False)
anything = st.one_of(finite, st.just(np.nan), st.just(np.inf))


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(LAWS), st.lists(anything, min_size=6, max_size=6),
       st.lists(st.floats(0.07, 0.21), min_size=6, max_size=6), st.integers(1, 4))
def test_every_law_keeps_every_limit_whatever_it_is_given(name, noise, prev, cycles):
    law = make_law(name)
    f = features_of(START) + np.array(noise).reshape(2, 3) * 1e-3
    previous = np.array(prev).reshape(2, 3)
    for _ in range(cycles):
        out = law.step(CTX, f, features_of(GOAL), START, previous, 0.1)
        assert np.all(np.isfinite(out.setpoint_m))
        assert np.all(out.setpoint_m >= LIMITS.length_min_m)
        assert np.all(out.setpoint_m <= LIMITS.length_max_m)
        start = np.clip(previous, LIMITS.length_min_m, LIMITS.length_max_m)
        assert np.all(np.abs(out.setpoint_m - start) <= LIMITS.max_speed_mps * 0.1 + 1e-12)
        if not np.all(np.isfinite(f)):
            assert out.held
        previous = out.setpoint_m


def simulate(law, cycles=150, plant_radius=RADIUS * 1.1, lag=0.0):
    """A PCC plant with the wrong radius, seen by a perfect camera; returns the final
    features' error per section (px)."""
    true = START.copy()
    setpoint = START.copy()
    ref = features_of(GOAL)
    for _ in range(cycles):
        q = bend_from_lengths(true, plant_radius)
        f = features_from_points(transform_points(CAM_T_BASE, feature_points(q, OFFSET)), INTR)
        est = lengths_from_arc(*_arcs(q), RADIUS)
        setpoint = law.step(CTX, f, ref, est, setpoint, 0.1).setpoint_m
        true = true + (1 - lag) * (setpoint - true)
    return np.linalg.norm(f[:, :2] - ref[:, :2], axis=1)


def _arcs(q):
    s = q[:, 0]
    theta = np.hypot(q[:, 1], q[:, 2])
    return s, theta / s, np.arctan2(q[:, 2], q[:, 1])


@pytest.mark.parametrize("name", ["paper", "broyden", "integral"])
def test_whole_shape_laws_bring_every_section_to_its_reference(name):
    assert np.all(simulate(make_law(name)) < 0.5)


def test_the_end_effector_law_brings_only_the_tip():
    err = simulate(make_law("end_effector"))
    assert err[-1] < 0.5 and err[0] > 5.0


def test_broyden_learns_the_plant_map_from_the_motion_it_sees():
    """A linear plant, points = p0 + A (l - l0), seen through the camera: the law's secant
    updates (its own step) drive its estimate to A along the directions its inputs explore."""
    rng = np.random.default_rng(0)
    law = BroydenLaw(alpha=1.0)
    a = np.eye(6) + 0.3 * rng.normal(size=(6, 6))
    p0 = transform_points(CAM_T_BASE, feature_points(bend_from_lengths(START, RADIUS), OFFSET))
    ref = features_of(GOAL)
    lengths = START.copy()
    for _ in range(200):
        points = p0 + (a @ (lengths - START).ravel()).reshape(2, 3)
        law.step(CTX, features_from_points(points, INTR), ref, START, lengths, 0.1)
        lengths = lengths + rng.normal(size=(2, 3)) * 1e-3
    np.testing.assert_allclose(law.jacobian, a, atol=1e-6)


def test_integral_action_removes_the_error_a_drift_leaves():
    """The paper's law integrates its velocity into the setpoint, so a constant offset (a
    deadband, backlash, a wrong radius) leaves no error; a constant drift (a tendon creeping
    on its spool, 0.1 mm/s) leaves drift / gain. The integral law removes that too."""

    def run(law):
        true, setpoint, ref = START.copy(), START.copy(), features_of(GOAL)
        for _ in range(400):
            q = bend_from_lengths(true, RADIUS)
            f = features_from_points(transform_points(CAM_T_BASE, feature_points(q, OFFSET)),
                                     INTR)
            new = law.step(CTX, f, ref, true, setpoint, 0.1).setpoint_m
            true = true + (new - setpoint) + np.array([[1e-5, 0, 0], [0, 0, 0]])
            setpoint = new
        return np.linalg.norm(f[:, :2] - ref[:, :2], axis=1).max()

    paper, integral = run(make_law("paper")), run(make_law("integral"))
    assert paper > 1.0 and integral < 0.1 * paper, (paper, integral)


def test_the_integral_winds_up_neither_far_away_nor_at_a_limit():
    law = IntegralLaw()
    far = features_of(GOAL) + np.array([[40.0, 0, 0], [40.0, 0, 0]])
    law.step(CTX, far, features_of(GOAL), GOAL, GOAL, 0.1)
    assert not np.any(law.integral)                       # far: the paper's law
    near = features_of(GOAL) + np.array([[2.0, 0, 0], [1.0, 0, 0]])
    law.step(CTX, near, features_of(GOAL), GOAL, GOAL, 0.1)
    assert np.any(law.integral)
    law._frozen = True                                    # the last command hit a limit
    before = law.integral.copy()
    law.step(CTX, near, features_of(GOAL), GOAL, GOAL, 0.1)
    np.testing.assert_array_equal(law.integral, before)


# A tapered robot with four tendons a section routed from the base (tests/core's
# test_tendon_routing robot), its stops the sums of the sections' ranges along each path.
TAPERED = TendonRouting(radii_m=(0.014, 0.011, 0.008),
                        angles_rad=tuple(np.deg2rad([90.0, 180.0, 270.0, 0.0]) + 0.5 * k
                                         for k in range(3)), routing="from_base")
SECTION_MIN, SECTION_MAX = np.array([0.09, 0.08, 0.07]), np.array([0.16, 0.14, 0.12])
TAPERED_LIMITS = TendonLimits(np.repeat(np.cumsum(SECTION_MIN)[:, None], 4, axis=1),
                              np.repeat(np.cumsum(SECTION_MAX)[:, None], 4, axis=1), 0.02)
CAM3_T_BASE = make_transform(wxyz_to_matrix([0.7071068, -0.7071068, 0, 0]), [0, -0.3, 0.95])
TAPERED_CTX = LawContext(INTR, CAM3_T_BASE[:3, :3], TAPERED, OFFSET, 0.5, TAPERED_LIMITS)


def tapered_features(bend):
    """The camera's view of a shape (bend coordinates, the plant's truth)."""
    return features_from_points(transform_points(CAM3_T_BASE, feature_points(bend, OFFSET)),
                                INTR)


def tapered_lengths(s, kappa, phi):
    return TAPERED.lengths(bend_from_arc(np.array(s), np.array(kappa), np.array(phi))
                           ).reshape(3, 4)


T_START = tapered_lengths([0.12, 0.11, 0.10], [2.0, 3.0, 3.0], [0.3, 2.0, 4.0])
T_GOAL = tapered_lengths([0.13, 0.10, 0.09], [3.0, 4.0, 4.5], [0.4, 3.5, 1.6])


@pytest.mark.parametrize("name", ["paper", "broyden", "integral"])
def test_four_tendons_routed_from_the_base_bring_a_tapered_robot_to_its_reference(name):
    """A plant with radii 10 % off the model's (its shape the least-squares one of the motor
    lengths: tendon routing of its own), seen by a perfect camera."""
    plant = TAPERED.scaled(1.1)
    law, setpoint, ref = make_law(name), T_START.copy(), tapered_features(
        TAPERED.bend_from_lengths(T_GOAL))
    for _ in range(200):
        q = plant.bend_from_lengths(setpoint)
        f = tapered_features(q)
        est = TAPERED.lengths(q).reshape(3, 4)      # what the image shows, by the model
        out = law.step(TAPERED_CTX, f, ref, est, setpoint, 0.1)
        assert np.all(out.setpoint_m >= TAPERED_LIMITS.length_min_m - 1e-12)
        assert np.all(out.setpoint_m <= TAPERED_LIMITS.length_max_m + 1e-12)
        setpoint = out.setpoint_m
    assert np.all(np.linalg.norm(f[:, :2] - ref[:, :2], axis=1) < 0.5)


@pytest.mark.parametrize("name", LAWS)
def test_a_pretension_left_in_the_setpoint_is_taken_out(name):
    """At the reference, a setpoint with a part in the null space (a stop clipped one tendon
    and not its antagonist) comes back to lengths a shape has (every tendon as long as its
    path): the part falls by (1 - gain dt) a cycle and the shape does not move."""
    null = TAPERED.null_space()
    drift = (null @ np.array([0.002, -0.001, 0.0015])).reshape(3, 4)
    setpoint = T_GOAL + drift
    ref = tapered_features(TAPERED.bend_from_lengths(T_GOAL))
    law = make_law(name)
    for _ in range(30):
        setpoint = law.step(TAPERED_CTX, ref, ref, T_GOAL, setpoint, 0.1).setpoint_m
    left = np.linalg.norm(null.T @ setpoint.ravel()) / np.linalg.norm(null.T @ drift.ravel())
    np.testing.assert_allclose(left, 0.95 ** 30, rtol=1e-6)
    np.testing.assert_allclose(TAPERED.bend_from_lengths(setpoint),
                               TAPERED.bend_from_lengths(T_GOAL), atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.sampled_from(LAWS), st.lists(st.floats(-0.01, 0.01), min_size=6, max_size=6))
def test_a_moving_references_feedforward_moves_the_setpoint_by_its_own_motion(name, velocity):
    """At the reference (no error) a law's command is the reference's own motion, fed forward,
    and within the speed limit whatever the feedforward asks."""
    law = make_law(name)
    ff = np.array(velocity).reshape(2, 3)
    out = law.step(CTX, features_of(GOAL), features_of(GOAL), GOAL, GOAL, 0.1, ff)
    assert np.allclose(out.setpoint_m, GOAL + ff * 0.1, atol=1e-9)
    fast = law.step(CTX, features_of(GOAL), features_of(GOAL), GOAL, GOAL, 0.1, ff * 100)
    assert np.all(np.abs(fast.setpoint_m - GOAL) <= LIMITS.max_speed_mps * 0.1 + 1e-12)


def test_the_feedforward_keeps_up_with_a_moving_reference_that_feedback_alone_lags():
    """A PCC plant following a reference that moves at a constant tendon speed: the paper's law
    alone lags by speed / gain; with the feedforward the lag is below a cycle's motion."""
    speed = np.array([[0.004, -0.004, 0.0], [0.0, 0.004, -0.004]])      # m/s, 2 s of it
    lags = {}
    for fed in (False, True):
        law, setpoint = make_law("paper"), START.copy()
        for k in range(1, 21):
            ref_lengths = START + speed * 0.1 * k
            q = bend_from_lengths(setpoint, RADIUS)
            f = features_from_points(transform_points(CAM_T_BASE, feature_points(q, OFFSET)),
                                     INTR)
            setpoint = law.step(CTX, f, features_of(ref_lengths), setpoint, setpoint, 0.1,
                                speed if fed else None).setpoint_m
        lags[fed] = np.max(np.abs(setpoint - ref_lengths))
    assert lags[False] > 0.5 * 0.004 / 0.5          # feedback alone: about speed / gain
    assert lags[True] < 0.004 * 0.1                  # within a cycle's motion


NITI = TendonRouting(radii_m=(0.0045,) * 3,
                     angles_rad=tuple(np.deg2rad([90.0, 210.0, 330.0]) + np.deg2rad(30.0 * k)
                                      for k in range(3)),
                     routing="from_base", fixed_lengths_m=(0.06, 0.0625, 0.064),
                     pretension_m=0.001)
NITI_REACH = 0.0045 * np.pi / 2
NITI_LIMITS = TendonLimits(*(NITI.lengths(np.zeros((3, 3))).reshape(3, 3) + sign * np.cumsum(
    [NITI_REACH] * 3)[:, None] for sign in (-1, 1)), 0.02)
NITI_CTX = LawContext(INTR, CAM_T_BASE[:3, :3], NITI, OFFSET, 0.5, NITI_LIMITS)


@pytest.mark.parametrize("name", ["paper", "integral", "end_effector"])
def test_a_slack_tendon_of_a_fixed_length_section_is_taken_up_and_the_shape_stays(name):
    """At the reference, sections of fixed length: the setpoint's tendons of the second
    section paid out 2 mm beyond what the image shows (slack: its bend would come from two of
    its tendons, or one). The law pulls them in together, in the null space (the model's shape
    does not move), until the least taut is as taut as the pretension: its length the shape's,
    at (1 - gain dt) a cycle. Every tendon pulled 2 mm past that: paid back out to the rest's
    pretension (here the shape's), no further."""
    q = np.column_stack([NITI.fixed_lengths_m, [[0.3, -0.2], [0.1, 0.4], [-0.3, 0.2]]])
    shown = NITI.lengths(q).reshape(3, 3)                   # the shape the image shows
    pts = transform_points(CAM_T_BASE, feature_points(q, OFFSET))
    ref = features_from_points(pts, INTR)
    slack = np.zeros((3, 3))
    slack[1] = 0.002
    setpoint = shown + slack
    law = make_law(name)
    for _ in range(40):
        setpoint = law.step(NITI_CTX, ref, ref, shown, setpoint, 0.1).setpoint_m
    np.testing.assert_allclose(NITI.bend_from_lengths(setpoint), q, atol=1e-9)
    np.testing.assert_allclose(setpoint, shown, atol=0.002 * 0.95 ** 40 + 1e-9)
    setpoint = shown - 0.002
    for _ in range(40):
        setpoint = law.step(NITI_CTX, ref, ref, shown, setpoint, 0.1).setpoint_m
        assert np.all(setpoint <= shown + 1e-12)               # never past taut
    np.testing.assert_allclose(NITI.bend_from_lengths(setpoint), q, atol=1e-9)
    np.testing.assert_allclose(setpoint, shown, atol=0.002 * 0.95 ** 40 + 1e-9)
