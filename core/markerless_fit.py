"""The robot's arcs fitted to what the depth camera sees of its body, without markers (issue 22:
the fit; the loop does not use it yet).

1. Points: the aligned depth image's pixels inside the predicted shape's silhouette (the
   backbone of the prediction, projected, with a margin; every `stride`-th pixel), deprojected
   and moved into the base frame, and kept when they lie within `gate_m` of the predicted tube.
   Segmenting by the prediction, not by a background image: the robot hangs in front of the
   camera from start-up, so no frame shows the scene without it, and the wall, the table and
   the mounting bar are all far from the tube (10 cm and more) where the robot is near it.
2. The fit (scipy.optimize.least_squares, soft-L1 so that a cable or a hole does not pull):
   - every point's distance to the tube surface (core.tube_fit), in m;
   - the silhouette: backbone points sampled along the estimate should project onto the robot's
     pixels; the residual is the distance transform (px) of the kept points' mask at each one's
     pixel, times `silhouette_weight`. The surface alone cannot see a backbone too long (a
     longer tube still holds every point); this term can, where the image ends;
   - a weak prior on the bend coordinates (the motors' tendon lengths through the model), for
     what neither sees: where one section ends on a tube of one curvature.

Measured on the simulated camera (1280x720, D435 depth noise, no markers drawn), 8 sampled
references at rest each, from a prior that bends 10 % too much: the mean distance to the true
backbone 1.12 mm mean (0.54-2.54) for 2 sections and 1.16 mm (0.59-1.61) for 3, from a prior's
0.4-9.8 and 3.9-15.6 mm (tests/core/test_markerless_fit.py). Not yet good enough: the tip, 0.6-
8.5 mm off for 2 sections and once 26 mm for 3 (a tip running along the camera's line of sight,
which neither term sees), and the time, 120-300 ms a frame (issue 22 asks for 33 ms).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import least_squares

from core.backbone_error import distances_to_polyline
from core.camera_model import Intrinsics, deproject, project, transform_points
from core.tube_fit import backbone_polyline, tube_residuals


@dataclass(frozen=True)
class MarkerlessSettings:
    stride: int = 3                  # every stride-th pixel of the silhouette's box
    margin_px: int = 40              # the box around the predicted backbone
    gate_m: float = 0.03             # a point this far beyond the predicted tube is not the robot
    max_points: int = 1500
    silhouette_samples: int = 10     # backbone points a section for the silhouette term
    silhouette_weight: float = 0.002  # m per px
    prior_weight: float = 0.2        # on the bend coordinates (m, and m rad)
    loss_scale_m: float = 0.003      # soft-L1's knee
    max_evaluations: int = 30


@dataclass(frozen=True)
class MarkerlessFit:
    bend: np.ndarray                 # (N, 3)
    points: int                      # body points used
    surface_rms_m: float             # the points' rms distance to the fitted tube's surface


def body_points(depth_m: np.ndarray, predicted_bend, intrinsics: Intrinsics,
                cam_T_base: np.ndarray, body_radius_m: float,
                settings: MarkerlessSettings = MarkerlessSettings()):
    """(points (P, 3) base frame, mask (H, W) uint8 of the robot's pixels) from a depth image
    (H, W) in m (0: no depth) near the predicted shape (N, 3)."""
    s = settings
    h, w = depth_m.shape
    verts, _ = backbone_polyline(predicted_bend, 8)
    uv = project(transform_points(cam_T_base, verts), intrinsics)
    u0, v0 = np.maximum(np.floor(uv.min(axis=0)).astype(int) - s.margin_px, 0)
    u1, v1 = np.minimum(np.ceil(uv.max(axis=0)).astype(int) + s.margin_px, [w, h])
    mask = np.zeros((h, w), np.uint8)
    if u0 >= u1 or v0 >= v1:
        return np.zeros((0, 3)), mask
    vs, us = np.mgrid[v0:v1:s.stride, u0:u1:s.stride]
    z = depth_m[vs, us]
    seen = z > 0
    pixels = np.stack([us[seen], vs[seen]], axis=1)
    base = transform_points(np.linalg.inv(cam_T_base),
                            deproject(pixels.astype(float), z[seen], intrinsics))
    near = distances_to_polyline(base, verts) < body_radius_m + s.gate_m
    kept = pixels[near]
    mask[kept[:, 1], kept[:, 0]] = 1
    # The strided samples, grown back into a solid silhouette.
    size = 2 * s.stride + 1
    mask = cv2.dilate(mask, np.ones((size, size), np.uint8))
    return base[near], mask


def fit_arcs(points, mask, prior_bend, start_bend, intrinsics: Intrinsics,
             cam_T_base: np.ndarray, body_radius_m: float,
             settings: MarkerlessSettings = MarkerlessSettings(), rng=None) -> MarkerlessFit:
    """The arcs (N, 3) whose tube best holds the body points (P, 3, base frame) and whose
    backbone stays on the mask's pixels, near prior_bend, from start_bend."""
    s = settings
    points = np.asarray(points, float)
    if len(points) > s.max_points:
        rng = np.random.default_rng(0) if rng is None else rng
        points = points[rng.choice(len(points), s.max_points, replace=False)]
    prior = np.asarray(prior_bend, float)
    n = len(prior)
    outside = cv2.distanceTransform((1 - mask).astype(np.uint8), cv2.DIST_L2, 5).astype(float)
    grad_v, grad_u = np.gradient(outside)
    h, w = mask.shape
    rot = cam_T_base[:3, :3]

    def silhouette(q):
        verts, verts_jac = backbone_polyline(q, s.silhouette_samples)
        cam = transform_points(cam_T_base, verts)
        uv = project(cam, intrinsics)
        ui = np.clip(np.rint(uv[:, 0]).astype(int), 0, w - 1)
        vi = np.clip(np.rint(uv[:, 1]).astype(int), 0, h - 1)
        x, y, z = cam.T
        d_uv = np.zeros((len(cam), 2, 3))                 # d(u, v)/d(camera point)
        d_uv[:, 0, 0], d_uv[:, 0, 2] = intrinsics.fx / z, -intrinsics.fx * x / z**2
        d_uv[:, 1, 1], d_uv[:, 1, 2] = intrinsics.fy / z, -intrinsics.fy * y / z**2
        g = np.stack([grad_u[vi, ui], grad_v[vi, ui]], axis=1)
        return outside[vi, ui], np.einsum("pa,pab,bc,pcq->pq", g, d_uv, rot, verts_jac)

    def both(x):
        q = x.reshape(n, 3)
        r_surface, j_surface = tube_residuals(q, points, body_radius_m)
        r_sil, j_sil = silhouette(q)
        return (np.concatenate([r_surface, s.silhouette_weight * r_sil,
                                s.prior_weight * (x - prior.ravel())]),
                np.vstack([j_surface, s.silhouette_weight * j_sil,
                           s.prior_weight * np.eye(3 * n)]))

    result = least_squares(lambda x: both(x)[0], np.asarray(start_bend, float).ravel(),
                           jac=lambda x: both(x)[1], loss="soft_l1", f_scale=s.loss_scale_m,
                           max_nfev=s.max_evaluations)
    bend = result.x.reshape(n, 3)
    surface, _ = tube_residuals(bend, points, body_radius_m)
    return MarkerlessFit(bend, len(points), float(np.sqrt(np.mean(surface**2))))
