"""Camera-to-base calibration from markers observed at known tendon lengths.

The robot is held at a few poses; at each, the markers' features [u, v, log Z] are observed.
The model predicts the same markers in the base frame from the tendon lengths. Two steps:

1. a rigid fit (Kabsch, via scipy's Rotation.align_vectors) of the deprojected markers to the
   predicted ones, with the nominal tendon map;
2. a refinement on reprojection (scipy.optimize.least_squares) of the camera pose together with
   an effective tendon radius (every section's eyelet radius times one factor): the real
   robot's bending per tendon-length difference is not the nominal one, and a pose fitted to
   the nominal shape would absorb that error.

Pixels carry the fit; depth enters with a small weight (a depth camera's error is mm-sized).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from core.camera_model import Intrinsics, points_from_features, project, transform_points
from core.pcc import feature_points
from core.rotations import make_transform
from core.tendon_routing import TendonRouting

DEPTH_WEIGHT_PX_PER_MM = 0.2


@dataclass(frozen=True)
class CalibrationResult:
    cam_T_base: np.ndarray          # 4x4
    radius_scale: float             # effective / nominal eyelet radius, the refinement's
    residual_px_rms: float
    residual_mm_rms: float          # 3-D distance, observed marker to fitted one
    residual_px_max: float
    markers: int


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


def calibrate_camera(lengths_m: np.ndarray, features: np.ndarray, visible: np.ndarray,
                     intrinsics: Intrinsics, tendons: TendonRouting,
                     marker_offset_m) -> CalibrationResult:
    """lengths_m (P, N, T) at each pose, features (P, N, 3) observed, visible (P, N) bool;
    tendons: the model's tendon map."""
    lengths_m = np.asarray(lengths_m, float)
    feats = np.asarray(features, float)[visible]
    cam_obs = points_from_features(feats, intrinsics)
    base_nominal = predicted_markers_base(lengths_m, tendons, marker_offset_m)[visible]
    if len(feats) < 4:
        raise ValueError(f"{len(feats)} markers seen: a calibration needs at least 4")
    start = rigid_fit(base_nominal, cam_obs)
    x0 = np.concatenate([Rotation.from_matrix(start[:3, :3]).as_rotvec(), start[:3, 3], [0.0]])

    def pose(x):
        return make_transform(Rotation.from_rotvec(x[:3]).as_matrix(), x[3:6])

    def predicted(x):
        base = predicted_markers_base(lengths_m, tendons.scaled(float(np.exp(x[6]))),
                                      marker_offset_m)[visible]
        return transform_points(pose(x), base)

    def residuals(x):
        cam = predicted(x)
        duv = project(cam, intrinsics) - feats[:, :2]
        dz_mm = (cam[:, 2] - cam_obs[:, 2]) * 1e3 * DEPTH_WEIGHT_PX_PER_MM
        return np.concatenate([duv.ravel(), dz_mm])

    fit = least_squares(residuals, x0, x_scale=[0.01] * 3 + [0.005] * 3 + [0.05],
                        bounds=([-np.inf] * 6 + [np.log(0.5)], [np.inf] * 6 + [np.log(2.0)]))
    cam = predicted(fit.x)
    duv = np.linalg.norm(project(cam, intrinsics) - feats[:, :2], axis=1)
    d3 = np.linalg.norm(cam - cam_obs, axis=1) * 1e3
    return CalibrationResult(pose(fit.x), float(np.exp(fit.x[6])),
                             float(np.sqrt(np.mean(duv**2))), float(np.sqrt(np.mean(d3**2))),
                             float(duv.max()), int(len(feats)))


def pose_difference(a_T: np.ndarray, b_T: np.ndarray) -> tuple[float, float]:
    """(translation m, rotation deg) between two transforms."""
    dt = float(np.linalg.norm(a_T[:3, 3] - b_T[:3, 3]))
    dr = Rotation.from_matrix(a_T[:3, :3] @ b_T[:3, :3].T).magnitude()
    return dt, float(np.degrees(dr))
