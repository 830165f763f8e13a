"""Robot state from the image: PCC arcs fitted to the observed feature points, section by section.

Pixel + depth -> 3-D point in the camera frame -> robot base frame -> the base frame of each
section in turn (given the arcs already fitted below it) -> the arc whose feature point lands
there -> tendon lengths (the model's tendon map, core.tendon_routing).

An arc starts tangent to its base z axis, so a tip point alone fixes it (DESIGN.md):
    r = hypot(x, y), theta = 2 atan2(r, z), w = theta (x, y) / r, s = theta (r^2 + z^2) / (2 r).
When the marker sits off the backbone (offset m in the tip frame) the point is p(q) + R(q) m; the
closed form of p - m seeds a few Newton steps on that exact equation (3 equations, 3 unknowns,
analytic Jacobian from core.pcc). A section of fixed length (the tendon map's fixed_lengths_m)
has two unknowns, its bend: Gauss-Newton on the same equation with s held at its length, from
that free arc's bend, finds the bend whose marker point comes nearest (bend_at_length).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.camera_model import points_from_features, transform_points
from core.pcc import section_transform
from core.pcc_kernels import arc_to_feature_point, chain_poses, feature_jacobian
from core.rotations import invert_transform
from core.tendon_routing import TendonRouting


def bend_from_tip_point(point) -> np.ndarray:
    """The arc (bend coordinates) whose tip is at `point` (3,) in its base frame."""
    x, y, z = (float(c) for c in point)
    r = np.hypot(x, y)
    if r < 1e-12 * max(abs(z), 1e-12):
        theta_over_r = 2.0 / z if z > 0 else 0.0
    else:
        theta_over_r = 2.0 * np.arctan2(r, z) / r
    return np.array([0.5 * (r * r + z * z) * theta_over_r, theta_over_r * x, theta_over_r * y])


def bend_from_feature_point(point, marker_offset_m, iterations: int = 8,
                            tol_m: float = 1e-10) -> tuple[np.ndarray, float]:
    """The arc whose marker point p(q) + R(q) m is at `point`; returns (q, residual in m).
    Newton's method from the arc through point - m, compiled
    (core.pcc_kernels.arc_to_feature_point): every section, every cycle."""
    target = np.asarray(point, float)
    m = np.asarray(marker_offset_m, float)
    q = bend_from_tip_point(target - m)
    if not np.any(m):
        return q, 0.0
    # Writable copies: the kernel's signature (offsets often come as broadcast, read-only views).
    q, residual = arc_to_feature_point(np.array(target.reshape(3)), np.array(m.reshape(3)), q,
                                       int(iterations), float(tol_m))
    return q, float(residual)


def bend_at_length(point, marker_offset_m, length_m: float, q0, iterations: int = 12,
                   tol_m: float = 1e-12) -> tuple[np.ndarray, float]:
    """The arc of length length_m whose marker point p(q) + R(q) m comes nearest `point` (3,)
    in its base frame (least squares in its bend, Gauss-Newton from q0's); returns (q, the
    distance left in m)."""
    target = np.asarray(point, float).reshape(3)
    m = np.array(marker_offset_m, float).reshape(1, 3)     # a writable copy: the kernel's type
    q = np.array(q0, float).reshape(1, 3)
    q[0, 0] = length_m
    diff = np.full(3, np.inf)
    for _ in range(iterations):
        pose = chain_poses(q)[0]
        diff = pose[:3, 3] + pose[:3, :3] @ m[0] - target
        step = np.linalg.lstsq(feature_jacobian(q, m)[:, 1:], diff, rcond=None)[0]
        q[0, 1:] -= step
        if np.linalg.norm(step) < tol_m:
            break
    pose = chain_poses(q)[0]
    return q[0], float(np.linalg.norm(pose[:3, 3] + pose[:3, :3] @ m[0] - target))


@dataclass(frozen=True)
class ShapeEstimate:
    bend: np.ndarray          # (N, 3) bend coordinates per section
    lengths_m: np.ndarray     # (N, T) tendon lengths by the model's tendon map
    stale: np.ndarray         # (N,) bool: marker not seen this frame, previous arc kept
    fit_residual_m: np.ndarray  # (N,) distance left between the fitted and observed point


def estimate_shape(features, visible, previous_bend, *, intrinsics, base_T_cam,
                   tendons: TendonRouting, marker_offset_m) -> ShapeEstimate:
    """Fit the PCC arcs to the observed features.

    features: (N, 3) rows [u, v, log Z] (rows of unseen markers are ignored); visible: (N,) bool;
    previous_bend: (N, 3), kept for sections whose marker is not visible; base_T_cam: 4x4 mapping
    camera coordinates to base coordinates; marker_offset_m: (3,) for every section, or (N, 3)
    one per section (the marker each was read from)."""
    f = np.asarray(features, float)
    seen = np.asarray(visible, bool) & np.all(np.isfinite(f), axis=1)
    points_base = transform_points(base_T_cam, points_from_features(np.where(seen[:, None], f, 0.0),
                                                                    intrinsics))
    bends = np.array(previous_bend, float, copy=True)
    residual = np.zeros(len(f))
    offsets = np.broadcast_to(np.asarray(marker_offset_m, float), (len(f), 3))
    fixed = tendons.fixed_lengths_m
    acc = np.eye(4)  # base frame of the current section
    for k in range(len(f)):
        if seen[k]:
            local = transform_points(invert_transform(acc), points_base[k])
            bends[k], residual[k] = bend_from_feature_point(local, offsets[k])
            if fixed is not None:
                bends[k], residual[k] = bend_at_length(local, offsets[k], fixed[k], bends[k])
        acc = acc @ section_transform(bends[k])
    return ShapeEstimate(bends, tendons.lengths(bends).reshape(len(f), -1), ~seen, residual)

