import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.camera_model import Intrinsics, features_from_points, transform_points
from core.pcc import feature_points
from core.rotations import make_transform, wxyz_to_matrix
from core.servo.laws import LawContext, PaperLaw
from core.servo.limits import Damping, ServoStep, TendonLimits, dls_pinv, limit_setpoint
from core.shape_jacobian import shape_jacobian
from core.tendon_routing import TendonRouting
from core.tendons import bend_from_lengths, lengths_from_arc
from tests.conftest import RADIUS, arcs_strategy

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock

INTR = Intrinsics()
CAM_T_BASE = make_transform(wxyz_to_matrix([0.7071068, -0.7071068, 0, 0]), [0, -0.25, 0.7])
OFFSET = np.array([0.0, 0.027, 0.0])

def servo_step(features, reference, estimated_lengths_m, previous_setpoint_m, *,
               intrinsics: Intrinsics, cam_R_base, tendon_radius_m: float, marker_offset_m,
               gain: float, dt_s: float, limits: TendonLimits,
               damping: Damping | None = None) -> ServoStep:
    """The loop's paper law (PaperLaw, fresh) as one call: features, reference (N, 3) rows
    [u, v, log Z]; lengths (N, 3) in m."""
    n = np.shape(estimated_lengths_m)[0]
    ctx = LawContext(intrinsics, cam_R_base, TendonRouting.uniform(n, tendon_radius_m),
                     np.asarray(marker_offset_m, float), gain, limits,
                     Damping() if damping is None else damping)
    return PaperLaw().step(ctx, features, reference, estimated_lengths_m, previous_setpoint_m,
                           dt_s)


LIMITS = TendonLimits()


def features_of(lengths):
    pts = transform_points(CAM_T_BASE, feature_points(bend_from_lengths(lengths, RADIUS), OFFSET))
    return features_from_points(pts, INTR)


def step(f, ref, lengths, prev, gain=0.5, dt=0.1):
    return servo_step(f, ref, lengths, prev, intrinsics=INTR, cam_R_base=CAM_T_BASE[:3, :3],
                      tendon_radius_m=RADIUS, marker_offset_m=OFFSET, gain=gain, dt_s=dt,
                      limits=LIMITS)


def test_error_decays_exponentially_with_the_right_sign():
    """de/dt = -gain e: a small step of the law shrinks the error by gain*dt, to first order."""
    lengths = lengths_from_arc(np.array([0.14, 0.12]), np.array([3.0, 4.0]),
                               np.array([0.3, 2.0]), RADIUS)
    ref = features_of(lengths + np.array([[0.0005, -0.0003, 0.0002], [0.0004, 0.0, -0.0004]]))
    f = features_of(lengths)
    out = step(f, ref, lengths, lengths, gain=0.5, dt=0.01)
    assert not out.held and out.speed_scale == 1.0
    new_f = features_of(out.setpoint_m)
    np.testing.assert_allclose(new_f - ref, (1 - 0.5 * 0.01) * (f - ref), atol=2e-3)


def test_opposite_sign_would_diverge():
    lengths = np.full((2, 3), 0.12)
    ref = features_of(lengths + 0.001)
    out = step(features_of(lengths), ref, lengths, lengths, gain=0.5, dt=0.01)
    e0 = np.linalg.norm(features_of(lengths) - ref)
    assert np.linalg.norm(features_of(out.setpoint_m) - ref) < e0
    wrong = 2 * lengths - out.setpoint_m  # the eye-in-hand sign
    assert np.linalg.norm(features_of(wrong) - ref) > e0


finite = st.floats(-1e6, 1e6, allow_nan=False)
anything = st.one_of(finite, st.just(np.nan), st.just(np.inf), st.just(-np.inf))


@given(st.lists(anything, min_size=6, max_size=6), st.lists(finite, min_size=6, max_size=6),
       st.lists(st.floats(0.0, 0.3), min_size=6, max_size=6),
       st.lists(st.floats(0.07, 0.21), min_size=6, max_size=6), st.floats(0.01, 100))
def test_every_setpoint_is_finite_inside_limits_and_speed(e, ref, lengths, prev, gain):
    f0 = features_of(np.full((2, 3), 0.12))
    f = f0 + np.array(e).reshape(2, 3) * [1, 1, 1e-6]
    r = f0 + np.array(ref).reshape(2, 3) * [1, 1, 1e-6]
    prev = np.array(prev).reshape(2, 3)
    out = step(f, r, np.array(lengths).reshape(2, 3), prev, gain=gain)
    assert np.all(np.isfinite(out.setpoint_m))
    assert np.all(out.setpoint_m >= LIMITS.length_min_m - 1e-12)
    assert np.all(out.setpoint_m <= LIMITS.length_max_m + 1e-12)
    start = np.clip(prev, LIMITS.length_min_m, LIMITS.length_max_m)
    assert np.all(np.abs(out.setpoint_m - start) <= LIMITS.max_speed_mps * 0.1 + 1e-12)


def test_nan_holds():
    lengths = np.full((2, 3), 0.1)
    f = features_of(lengths)
    f[1, 0] = np.nan
    out = step(f, features_of(lengths + 0.01), lengths, lengths)
    assert out.held
    np.testing.assert_array_equal(out.setpoint_m, lengths)


def test_speed_limit_keeps_direction():
    prev = np.full((1, 3), 0.1)
    vel = np.array([[0.1, -0.05, 0.02]])
    sp, scale, clipped = limit_setpoint(prev, vel, 0.1, LIMITS)
    np.testing.assert_allclose((sp - prev) / 0.1, vel * 0.2)
    assert abs(scale - 0.2) < 1e-12 and not clipped


@given(arcs_strategy(2, max_theta=2.0))
def test_dls_is_the_inverse_away_from_singularities(arcs):
    jac = shape_jacobian(lengths_from_arc(*arcs.T, RADIUS), RADIUS, OFFSET)
    inv, s_min = dls_pinv(jac, Damping())
    if s_min > Damping().threshold:
        np.testing.assert_allclose(inv @ jac, np.eye(6), atol=1e-8)
    assert np.all(np.isfinite(inv))
    assert np.linalg.norm(inv, 2) <= max(1 / s_min, 1 / (2 * Damping().max_damping)) * (1 + 1e-9)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0.09, 0.19), min_size=6, max_size=6),
       st.lists(st.floats(-3.0, 3.0), min_size=6, max_size=6))
def test_predicted_feature_velocity_is_the_models_image_of_the_command(start, ref_offset):
    """ServoStep.feature_velocity (J_img' J_shape v) against the model's own features before and
    after the commanded step, computed by forward kinematics (first order: a small step)."""
    intr = Intrinsics()
    cam_T_base = make_transform(wxyz_to_matrix([0.7071068, -0.7071068, 0, 0]), [0, -0.25, 0.7])
    offset = (0.0, 0.035, 0.0)

    def features(lengths):
        pts = feature_points(bend_from_lengths(lengths, 0.02), offset)
        return features_from_points(transform_points(cam_T_base, pts), intr)

    l0 = np.array(start).reshape(2, 3)
    f0 = features(l0)
    ref = f0 + np.array(ref_offset).reshape(2, 3) * [1.0, 1.0, 0.001]
    dt = 1e-3                         # a small step, so that first order is exact enough
    step = servo_step(f0, ref, l0, l0, intrinsics=intr, cam_R_base=cam_T_base[:3, :3],
                      tendon_radius_m=0.02, marker_offset_m=offset, gain=0.5, dt_s=dt,
                      limits=TendonLimits(0.08, 0.2, 0.02))
    moved = (features(step.setpoint_m) - f0) / dt
    np.testing.assert_allclose(step.feature_velocity, moved,
                               atol=2e-3 * max(1.0, np.abs(moved).max()))
