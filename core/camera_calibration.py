"""Camera-to-base calibration from markers observed at known tendon lengths.

The robot is held at a few poses; at each, the markers' features [u, v, log Z] are observed.
The model predicts the same markers in the base frame from the tendon lengths, but a real robot
sags under its weight and bends more or less per tendon-length difference than the model says
(its eyelet radius as built): a camera pose fitted to the predicted markers absorbs those errors
(on the realistic Cosserat profile such a fit left the camera 4 deg off). So the fit uses only
what the tendon lengths fix whatever the robot's weight and radius:

- a straight pose (every section's tendons equally long) hangs straight along the base's z
  axis, every section as long as its tendons (they are taut): its markers are where the model
  puts them;
- a planar pose (every section bent in one vertical plane through the base's z axis, as the
  calibration poses are) stays in that plane (its weight pulls in the plane too), so each
  marker's distance from the plane is known, n . m (n the plane's normal, m the marker's offset
  in its tip frame: every tip frame turns about n), whatever the bending.

The straight poses' markers lie on a line along the base's z axis: they fix the camera but for
its rotation about that axis (scipy.optimize.least_squares on their reprojection, from the
configured pose). The bent poses fix that rotation, each marker moved along its plane's normal
onto its plane and reprojected, if they are as planar as the model says; a robot whose motors
have a deadband and backlash is bent out of its plane by mm (the realistic profiles' by 1-6
mm), so the rotation they give is taken only when it is known to MAX_AXIS_ROTATION_SE_DEG (one
sigma, from the fit's residuals); else the configured rotation about the axis stays (an error
of a few tenths of a degree there moves a tip 0.1-0.2 m from the axis by under 1 mm). Then,
the pose fixed, the effective tendon radius (every section's eyelet radius times one factor)
that best predicts the bent markers is reported (it takes up the sag too).

Pixels carry the fit; depth enters with a small weight (a depth camera's error is mm-sized).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from core.camera_model import Intrinsics, points_from_features, project, transform_points
from core.pcc import feature_points
from core.rotations import invert_transform, make_transform
from core.tendon_routing import TendonRouting

DEPTH_WEIGHT_PX_PER_MM = 0.2
MAX_AXIS_ROTATION_SE_DEG = 0.1


@dataclass(frozen=True)
class CalibrationResult:
    cam_T_base: np.ndarray          # 4x4
    radius_scale: float             # effective / nominal eyelet radius, the refinement's
    residual_px_rms: float
    residual_mm_rms: float          # 3-D distance, observed marker to fitted one
    residual_px_max: float
    markers: int                    # the markers the fit used
    # The rotation about the robot's axis: from the bent poses (fitted), or the configured one
    # kept when they fix it no better than MAX_AXIS_ROTATION_SE_DEG (one sigma, axis_rotation_
    # se_deg; inf without bent poses).
    axis_rotation_fitted: bool = False
    axis_rotation_se_deg: float = float("inf")


def predicted_markers_base(lengths_m: np.ndarray, tendons: TendonRouting,
                           marker_offset_m) -> np.ndarray:
    """(P, N, 3) marker points in the base frame for (P, N, T) tendon lengths."""
    return np.array([feature_points(bend, marker_offset_m)
                     for bend in tendons.bend_from_lengths(np.asarray(lengths_m, float))])


def rigid_fit(base_points: np.ndarray, cam_points: np.ndarray) -> np.ndarray:
    """cam_T_base minimising sum |cam - (R base + t)|^2 over matched points (K, 3)."""
    cb, cc = base_points.mean(axis=0), cam_points.mean(axis=0)
    rot, _ = Rotation.align_vectors(cam_points - cc, base_points - cb)
    r = rot.as_matrix()
    return make_transform(r, cc - r @ cb)


def pose_constraints(lengths_m: np.ndarray, tendons: TendonRouting
                     ) -> tuple[np.ndarray, np.ndarray]:
    """For each pose (P, N, T): straight (P,) bool, and the unit normal (P, 3) of the vertical
    plane a bent pose lies in (zero for a straight one). Raises ValueError for a pose bent out
    of one plane."""
    bends = tendons.bend_from_lengths(np.asarray(lengths_m, float))
    w = bends[..., 1:]                                            # (P, N, 2) bend directions
    size = np.linalg.norm(w, axis=2)
    straight = np.all(size < 1e-9, axis=1)
    normals = np.zeros((len(bends), 3))
    for p in np.flatnonzero(~straight):
        u = w[p, np.argmax(size[p])] / size[p].max()
        if np.any(np.abs(w[p, :, 0] * u[1] - w[p, :, 1] * u[0]) > 1e-6 * size[p].max()):
            raise ValueError(f"calibration pose {p + 1} is not bent in one plane")
        normals[p] = [-u[1], u[0], 0.0]
    return straight, normals


def calibrate_camera(lengths_m: np.ndarray, features: np.ndarray, visible: np.ndarray,
                     intrinsics: Intrinsics, tendons: TendonRouting, marker_offset_m,
                     configured_cam_T_base: np.ndarray | None = None) -> CalibrationResult:
    """lengths_m (P, N, T) at each pose, features (P, N, 3) observed, visible (P, N) bool;
    tendons: the model's tendon map; marker_offset_m (3,) or (N, 3); configured_cam_T_base:
    the camera pose the calibration corrects (None: a rigid fit of every marker to the model).
    Every pose straight or bent in one plane; straight poses at two lengths or more."""
    lengths_m = np.asarray(lengths_m, float)
    visible = np.asarray(visible, bool)
    n = lengths_m.shape[1]
    offsets = np.broadcast_to(np.asarray(marker_offset_m, float), (n, 3))
    straight, normals = pose_constraints(lengths_m, tendons)
    feats = np.asarray(features, float)[visible]
    cam_obs = points_from_features(feats, intrinsics)
    base_nominal = predicted_markers_base(lengths_m, tendons, offsets)[visible]
    if len(feats) < 4:
        raise ValueError(f"{len(feats)} markers seen: a calibration needs at least 4")
    line = np.broadcast_to(straight[:, None], visible.shape)[visible]
    if line.sum() < 2 or np.ptp(base_nominal[line, 2]) < 0.02:
        raise ValueError("a calibration needs markers seen on straight poses at two heights "
                         "2 cm apart or more")
    bent = ~line
    plane_n = np.broadcast_to(normals[:, None], (*visible.shape, 3))[visible][bent]
    plane_c = np.einsum("ki,ki->k", plane_n,
                        np.broadcast_to(offsets, (*visible.shape, 3))[visible][bent])
    c0 = (rigid_fit(base_nominal, cam_obs) if configured_cam_T_base is None
          else np.asarray(configured_cam_T_base, float))

    def pose(x, axis_rad):
        """c0 corrected by a rotation (about the base's x, y, z) and a shift, base frame."""
        rot = Rotation.from_rotvec([x[0], x[1], axis_rad]).as_matrix()
        return c0 @ make_transform(rot, x[2:5])

    def image_residuals(cam, observed, obs_cam):
        duv = project(cam, intrinsics) - observed[:, :2]
        dz_mm = (cam[:, 2] - obs_cam[:, 2]) * 1e3 * DEPTH_WEIGHT_PX_PER_MM
        return np.concatenate([duv.ravel(), dz_mm])

    def on_line(cam_T_base):
        return transform_points(cam_T_base, base_nominal[line])

    def on_plane(cam_T_base):
        """The bent poses' markers moved along their plane's normal onto the plane."""
        obs = cam_obs[bent]
        distance = np.einsum("ki,ki->k", transform_points(invert_transform(cam_T_base), obs),
                             plane_n) - plane_c
        return obs - distance[:, None] * (plane_n @ cam_T_base[:3, :3].T)

    def fit_line(axis_rad, x0):
        return least_squares(lambda x: image_residuals(on_line(pose(x, axis_rad)), feats[line],
                                                       cam_obs[line]),
                             x0, x_scale=[0.01] * 2 + [0.005] * 3).x

    # The straight poses fix the camera but for its rotation about the robot's axis; the bent
    # ones fix that, if they are as planar as the model says (they are not when the motors'
    # deadband and backlash bend them out of plane: then the configured rotation stays).
    x = fit_line(0.0, np.zeros(5))
    axis_rad, axis_se_deg, axis_fitted = 0.0, float("inf"), False
    if bent.sum() >= 2:
        plane_fit = least_squares(lambda v: image_residuals(
            on_plane(pose(x, v[0])), feats[bent], cam_obs[bent]), [0.0], x_scale=[0.01])
        dof = max(plane_fit.fun.size - 1, 1)
        variance = np.sum(plane_fit.fun**2) / dof / max(float(plane_fit.jac[:, 0] @
                                                             plane_fit.jac[:, 0]), 1e-30)
        axis_se_deg = float(np.degrees(np.sqrt(variance)))
        if axis_se_deg <= MAX_AXIS_ROTATION_SE_DEG:
            # Trusted: the whole pose on both (the axis rotation and the shift are coupled).
            both = least_squares(lambda v: np.concatenate([
                image_residuals(on_line(pose(v, v[5])), feats[line], cam_obs[line]),
                image_residuals(on_plane(pose(v, v[5])), feats[bent], cam_obs[bent])]),
                np.append(x, plane_fit.x[0]), x_scale=[0.01] * 2 + [0.005] * 3 + [0.01])
            x, axis_rad, axis_fitted = both.x[:5], float(both.x[5]), True
    cam_T_base = pose(x, axis_rad)

    def bent_residuals(log_scale):
        base = predicted_markers_base(lengths_m, tendons.scaled(float(np.exp(log_scale[0]))),
                                      offsets)[visible][bent]
        return image_residuals(transform_points(cam_T_base, base), feats[bent], cam_obs[bent])

    radius_scale = 1.0
    if bent.any():
        radius_scale = float(np.exp(least_squares(
            bent_residuals, [0.0], bounds=([np.log(0.5)], [np.log(2.0)])).x[0]))
    # The fit's own figures, over the markers it used: each to where the constraints put it
    # (the bent markers' distance from the model's shape is the robot's sag, not the camera's
    # error; their distance from their planes, when the axis rotation was not taken from
    # them, is the motors' play).
    used = np.concatenate([line[line], bent[bent] & axis_fitted])
    at = np.concatenate([on_line(cam_T_base), on_plane(cam_T_base)])[used]
    observed = np.concatenate([feats[line], feats[bent]])[used]
    obs_cam = np.concatenate([cam_obs[line], cam_obs[bent]])[used]
    duv = np.linalg.norm(project(at, intrinsics) - observed[:, :2], axis=1)
    d3 = np.linalg.norm(at - obs_cam, axis=1) * 1e3
    return CalibrationResult(cam_T_base, radius_scale, float(np.sqrt(np.mean(duv**2))),
                             float(np.sqrt(np.mean(d3**2))), float(duv.max()), int(used.sum()),
                             axis_rotation_fitted=axis_fitted,
                             axis_rotation_se_deg=axis_se_deg)


def pose_difference(a_T: np.ndarray, b_T: np.ndarray) -> tuple[float, float]:
    """(translation m, rotation deg) between two transforms."""
    dt = float(np.linalg.norm(a_T[:3, 3] - b_T[:3, 3]))
    dr = Rotation.from_matrix(a_T[:3, :3] @ b_T[:3, :3].T).magnitude()
    return dt, float(np.degrees(dr))
