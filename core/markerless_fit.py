"""The robot's arcs fitted to what the depth camera sees of its body, without markers (issue 22;
core.markerless_tracker runs it frame after frame and judges it).

1. Points: the aligned depth image's pixels near the predicted shape, in the image (within its
   backbone's corridor) and in depth (within its depth range), deprojected into the base frame
   (max_points of them, drawn at random) and kept when they lie within `gate_m` of the
   predicted tube, leaving out the markers found (their plates stand off the body), what is
   nearest the base itself (the mount) and what lies past the end effector (what it holds).
   Segmenting by the prediction, not by a background image: the robot hangs in front of the
   camera from start-up, so no frame shows the scene without it, and the wall, the table and
   the mounting bar are all far from the tube (10 cm and more) where the robot is near it.
2. The fit (scipy.optimize.least_squares, soft-L1 so that a cable or a hole does not pull):
   every point's distance to the tube surface (core.tube_fit), in m, and a prior from the
   motors' tendon lengths through the model, for what the surface does not see (where one
   section ends on a tube of one curvature; how far a tip runs along the camera's line of
   sight): weak on the bend, strong on each section's length (the mean of its tendons' lengths
   whatever the eyelet radius); and, hybrid, each marker seen as a strong anchor on its tip.
   (A silhouette term, the backbone's vertices on the robot's pixels, changed no figure to
   0.01 mm once the points were gated by the prediction, and went.)

Measured on the simulated camera (1280x720, D435 depth noise, no markers drawn) by
tests/benchmarks/bench_markerless.py (in `make bench`; README "Markerless tracking").
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import least_squares

from core.camera_model import Intrinsics, deproject, project, transform_points
from core.pcc import backbone_points, feature_points
from core.shape_jacobian import feature_point_jacobian_bend
from core.tube_fit import closest_on_polyline, tube_residuals

# A found marker's quad grown about its centre by this much: its white quiet zone (a cell each
# side of six) and the plate's edge, which stand off the body's surface too.
MARKER_EXCLUSION_SCALE = 1.8


@dataclass(frozen=True)
class MarkerlessSettings:
    gate_m: float = 0.03             # a point this far beyond the predicted tube is not the robot
    # Past the predicted end effector (nearest the tip itself, beyond the last segment's end)
    # the robot is its end cap, within its radius of the tip: a point there more than this
    # beyond the cap is what the robot holds or reaches for (the gripper's load, a cup, a
    # handle), not the robot. The prediction is within a millimetre or two of the tip (the
    # last fit moved as the motors moved).
    tip_margin_m: float = 0.003
    max_points: int = 800
    tube_samples: int = 12           # backbone vertices a section, for the surface distance
    # On the bend coordinates (m, and m rad). Weak: the motors' bend is off by the eyelet
    # radius's error (10 % in the simulation); with 0.2 a section bent along the line of sight,
    # where the depth sees its curvature least, kept 6 % of that error (a 2.5 mm tip). With 0.1,
    # on the paper protocol's 20 references at rest (that prior, four frames each): tip max 3.1
    # -> 1.6 mm (2 sections), 2.6 -> 2.8 (3); in the loop, README "Markerless tracking".
    prior_weight: float = 0.1
    # On each section's length s: the mean of its tendons' lengths is its length whatever the
    # eyelet radius, so the motors know it far better than its bend. With 0.2 (the bend's old
    # weight) a tip running along the line of sight came out 34 mm off; with 3.0, 7 mm.
    length_prior_weight: float = 3.0
    loss_scale_m: float = 0.003      # soft-L1's knee
    max_evaluations: int = 30        # from the motors' shape (the first frame, a section lost)
    # From the last frame's fit moved by the motors (tracking): it starts close, and a frame's
    # time is bounded (issue 22: 33 ms p99); a fit this leaves short goes on from there the
    # next frame. Measured in the loop (3 sections): p99 28 -> 18 ms, the true tip unchanged.
    warm_evaluations: int = 8
    # On a marker seen (hybrid tracking): its point against the fitted arcs', m for m against
    # the points' surface distances; 800 points weigh as 800, one marker as this squared.
    anchor_weight: float = 10.0
    tolerance: float = 1e-8          # least_squares' xtol, ftol and gtol


@dataclass(frozen=True)
class MarkerlessFit:
    bend: np.ndarray                 # (N, 3)
    points: int                      # body points used


def body_points(depth_m: np.ndarray, predicted_bend, intrinsics: Intrinsics,
                cam_T_base: np.ndarray, body_radius_m,
                settings: MarkerlessSettings = MarkerlessSettings(), rng=None,
                exclude_quads=None):
    """(P, 3) points in the base frame, from a depth image (H, W) in m (0: no depth), near the
    predicted shape (N, 3): the pixels within the predicted tube's corridor in the image (its
    backbone drawn gate_m + radius thick) whose depth is within its depth range, up to
    max_points of them, deprojected and kept within gate_m of the predicted tube.
    exclude_quads: (K, 4, 2) pixel quads (markers found; NaN rows ignored) whose pixels, and
    their white border's, are not the body (a marker's plate stands off its surface)."""
    s = settings
    h, w = depth_m.shape
    verts = backbone_points(predicted_bend, 8)
    cam = transform_points(cam_T_base, verts)
    uv = project(cam, intrinsics)
    reach = float(np.max(body_radius_m)) + s.gate_m
    width_px = int(np.ceil(intrinsics.fx * reach / max(float(cam[:, 2].min()), 0.05)))
    # Only the corridor's bounding box is looked at: a fifth of the frame's pixels or less.
    x0, y0 = np.clip(np.floor(uv.min(axis=0)).astype(int) - width_px, 0, [w, h])
    x1, y1 = np.clip(np.ceil(uv.max(axis=0)).astype(int) + width_px + 1, 0, [w, h])
    if x0 >= x1 or y0 >= y1:
        return np.zeros((0, 3))
    corridor = np.zeros((y1 - y0, x1 - x0), np.uint8)
    cv2.polylines(corridor, [np.round(uv - [x0, y0]).astype(np.int32)], False, 1,
                  2 * width_px + 1)
    for quad in () if exclude_quads is None else np.asarray(exclude_quads, float):
        if np.all(np.isfinite(quad)):
            centre = quad.mean(axis=0)
            grown = centre + MARKER_EXCLUSION_SCALE * (quad - centre) - [x0, y0]
            cv2.fillConvexPoly(corridor, np.round(grown).astype(np.int32), 0)
    box = depth_m[y0:y1, x0:x1]
    band = (box > cam[:, 2].min() - reach) & (box < cam[:, 2].max() + reach)
    vs, us = np.nonzero(corridor.astype(bool) & band)
    vs, us = vs + y0, us + x0
    if len(vs) > s.max_points:
        rng = np.random.default_rng(0) if rng is None else rng
        pick = rng.choice(len(vs), s.max_points, replace=False)
        vs, us = vs[pick], us[pick]
    pixels = np.stack([us, vs], axis=1).astype(float)
    base = transform_points(np.linalg.inv(cam_T_base),
                            deproject(pixels, depth_m[vs, us], intrinsics))
    seg, t, closest = closest_on_polyline(verts, base)
    gap = np.linalg.norm(base - closest, axis=1)
    # A point nearest the base itself (before the first segment starts) is on what holds the
    # robot (its mounting bar, plate or clamp), not on the robot. One nearest the end effector
    # itself (past the last segment's end) and off its end cap is on what the robot holds (a
    # gripper-held cup pulled the last section 11-33 mm long); a point of the body that lies
    # past the tip's plane (a robot curled back) is nearest its own section, and stays.
    mount = (seg == 0) & (t <= 0.0)
    cap = float(np.atleast_1d(body_radius_m)[-1]) + s.tip_margin_m
    held = (seg == len(verts) - 2) & (t >= 1.0) & (gap > cap)
    return base[(gap < reach) & ~mount & ~held]


def fit_arcs(points, prior_bend, start_bend, body_radius_m,
             settings: MarkerlessSettings = MarkerlessSettings(), rng=None, anchors=None,
             marker_offset_m=(0.0, 0.0, 0.0), fixed_lengths_m=None) -> MarkerlessFit:
    """The arcs (N, 3) whose tube best holds the body points (P, 3, base frame), near
    prior_bend, from start_bend. anchors: (N, 3) base-frame points of the markers seen (NaN
    rows: none), each at marker_offset_m ((3,) or (N, 3)) in its section's tip frame: a strong
    term each. fixed_lengths_m (N,): sections of fixed length, their bends alone fitted."""
    s = settings
    points = np.asarray(points, float)
    anchored = np.zeros(len(prior_bend), bool) if anchors is None else \
        np.all(np.isfinite(anchors), axis=1)
    if len(points) == 0 and not np.any(anchored):
        raise ValueError("no body points near the predicted shape")
    if len(points) > s.max_points:
        rng = np.random.default_rng(0) if rng is None else rng
        points = points[rng.choice(len(points), s.max_points, replace=False)]
    prior = np.asarray(prior_bend, float)
    n = len(prior)
    weights = np.tile([s.length_prior_weight, s.prior_weight, s.prior_weight], n)
    # The unknowns: every bend coordinate, or for fixed lengths the bends (the lengths held).
    free = np.ones(3 * n, bool)
    base = np.asarray(start_bend, float).ravel().copy()
    if fixed_lengths_m is not None:
        free[0::3] = False
        base[0::3] = fixed_lengths_m
    rows = np.flatnonzero(np.repeat(anchored, 3))          # the anchored sections' x, y, z
    targets = np.zeros((0, 3)) if anchors is None else np.asarray(anchors, float)
    last: dict = {}

    def both(y):
        # least_squares asks for the residuals and then the Jacobian at the same y: one pass.
        if last.get("y") is None or not np.array_equal(last["y"], y):
            x = base.copy()
            x[free] = y
            q = x.reshape(n, 3)
            r, j = tube_residuals(q, points, body_radius_m, s.tube_samples)
            parts = [r, (weights * (x - prior.ravel()))[free]]
            jacs = [j[:, free], np.diag(weights)[free][:, free]]
            if len(rows):
                gap = feature_points(q, marker_offset_m) - targets
                parts.append(s.anchor_weight * gap[anchored].ravel())
                jacs.append(s.anchor_weight * feature_point_jacobian_bend(
                    q, marker_offset_m)[rows][:, free])
            last.update(y=y.copy(), out=(np.concatenate(parts), np.vstack(jacs)))
        return last["out"]

    result = least_squares(lambda y: both(y)[0], base[free],
                           jac=lambda x: both(x)[1], loss="soft_l1", f_scale=s.loss_scale_m,
                           max_nfev=s.max_evaluations, xtol=s.tolerance, ftol=s.tolerance,
                           gtol=s.tolerance)
    x = base.copy()
    x[free] = result.x
    return MarkerlessFit(x.reshape(n, 3), len(points))
