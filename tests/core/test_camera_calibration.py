"""The camera calibration recovers the camera from a robot that does not bend as the model says:
straight poses as modelled, bent ones sagging and over- or under-bending in their planes."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from core.camera_calibration import calibrate_camera, pose_constraints, pose_difference
from core.camera_model import Intrinsics, features_from_points, transform_points
from core.pcc import bend_from_arc, feature_points
from core.rotations import make_transform
from core.tendon_routing import TendonRouting

INTR = Intrinsics()
OFFSET = np.array([0.0, 0.03, 0.0])
# The shipped camera: 0.95 m in front of the base and 0.3 m above its tip's height, looking at
# the robot (base z down the image).
CONFIGURED = make_transform(Rotation.from_euler("x", -90, degrees=True).as_matrix(),
                            [0.0, -0.3, 0.95])


def calibration_bends(sections: int) -> np.ndarray:
    """(P, N, 3): straight at two lengths, each section bent alone in four directions, two S."""
    poses = [np.array([bend_from_arc(s, 0.0, 0.0)] * sections) for s in (0.1, 0.16)]
    for k in range(sections):
        for phi in (0.0, 90.0, 180.0, 270.0):
            pose = np.array([bend_from_arc(0.13, 0.0, 0.0)] * sections)
            pose[k] = bend_from_arc(0.13, 3.5, np.deg2rad(phi))
            poses.append(pose)
    for phi in (0.0, 90.0):
        poses.append(np.array([bend_from_arc(0.13, 3.0, np.deg2rad(phi + 180 * (k % 2)))
                               for k in range(sections)]))
    return np.array(poses)


def observed_features(bends, cam_T_base):
    points = np.array([feature_points(b, OFFSET) for b in bends])
    return features_from_points(transform_points(cam_T_base, points), INTR)


@settings(max_examples=20, deadline=None)
@given(sections=st.integers(2, 3), bend_factor=st.floats(0.5, 1.3),
       longer_m=st.floats(-0.01, 0.02), sag=st.floats(0.0, 0.3),
       error_deg=st.tuples(*[st.floats(-2.0, 2.0)] * 3),
       error_m=st.tuples(*[st.floats(-0.01, 0.01)] * 3))
def test_the_camera_is_recovered_whatever_the_bent_poses_do_in_their_planes(
        sections, bend_factor, longer_m, sag, error_deg, error_m):
    """The robot's truth: straight poses as the tendon lengths say; every bent pose in its own
    plane but bent bend_factor times as much, longer_m longer a section and each section
    turned down by sag of its bend (gravity's doing). The camera is where the configuration
    says, moved by error_*."""
    tendons = TendonRouting.uniform(sections, 0.02)
    nominal = calibration_bends(sections)
    lengths = tendons.lengths(nominal).reshape(len(nominal), sections, 3)
    truth = nominal.copy()
    bent = np.any(nominal[:, :, 1:] != 0, axis=(1, 2))
    truth[bent, :, 1:] *= bend_factor * (1 - sag * np.arange(sections) / sections)[:, None]
    truth[bent, :, 0] += longer_m
    cam_T_base = make_transform(
        Rotation.from_euler("xyz", error_deg, degrees=True).as_matrix() @ CONFIGURED[:3, :3],
        CONFIGURED[:3, 3] + np.array(error_m))
    visible = np.ones(nominal.shape[:2], bool)
    result = calibrate_camera(lengths, observed_features(truth, cam_T_base), visible, INTR,
                              tendons, OFFSET)
    dt, dr = pose_difference(result.cam_T_base, cam_T_base)
    assert dt < 1e-6 and dr < 1e-4, (dt, dr)
    assert result.axis_rotation_fitted and result.residual_px_rms < 1e-4
    # The effective radius: less bending per tendon-length difference reads as a wider radius.
    if sag == 0.0 and longer_m == 0.0:
        assert result.radius_scale == pytest.approx(1 / bend_factor, rel=1e-3)


def test_a_pose_bent_out_of_one_plane_is_refused():
    tendons = TendonRouting.uniform(2, 0.02)
    bends = np.array([[bend_from_arc(0.12, 3.0, 0.0), bend_from_arc(0.12, 3.0, 1.0)]])
    with pytest.raises(ValueError, match="pose 1 is not bent in one plane"):
        pose_constraints(tendons.lengths(bends).reshape(1, 2, 3), tendons)


def test_without_a_straight_pose_the_height_is_unknown_and_refused():
    tendons = TendonRouting.uniform(2, 0.02)
    bends = calibration_bends(2)[2:]
    lengths = tendons.lengths(bends).reshape(len(bends), 2, 3)
    with pytest.raises(ValueError, match="straight poses"):
        calibrate_camera(lengths, observed_features(bends, CONFIGURED),
                         np.ones(bends.shape[:2], bool), INTR, tendons, OFFSET)


def test_bent_poses_out_of_their_planes_leave_the_rotation_about_the_axis_configured():
    """Motors with a deadband turn each bent section's plane by a few degrees: the bent poses
    no longer fix the rotation about the robot's axis, so the configured one stays; the
    straight poses still give the rest of the camera pose exactly."""
    tendons = TendonRouting.uniform(3, 0.02)
    nominal = calibration_bends(3)
    lengths = tendons.lengths(nominal).reshape(len(nominal), 3, 3)
    truth = nominal.copy()
    turn = np.random.default_rng(0).uniform(-0.1, 0.1, truth.shape[:2])
    c, s = np.cos(turn), np.sin(turn)
    truth[..., 1], truth[..., 2] = (c * nominal[..., 1] - s * nominal[..., 2],
                                    s * nominal[..., 1] + c * nominal[..., 2])
    # A rotation vector with no z part: a turn about the base's x and y axes only.
    tilt = make_transform(Rotation.from_rotvec(np.deg2rad([1.0, -0.8, 0.0])).as_matrix(),
                          [0.004, -0.003, 0.006])
    cam_T_base = CONFIGURED @ tilt      # off about the base's x and y axes, and shifted
    result = calibrate_camera(lengths, observed_features(truth, cam_T_base),
                              np.ones(nominal.shape[:2], bool), INTR, tendons, OFFSET,
                              configured_cam_T_base=CONFIGURED)
    assert not result.axis_rotation_fitted and result.axis_rotation_se_deg > 0.1
    dt, dr = pose_difference(result.cam_T_base, cam_T_base)
    assert dt < 1e-6 and dr < 1e-4, (dt, dr)
