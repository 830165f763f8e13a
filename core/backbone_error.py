"""How far one backbone is from another: the state estimate's own truth figure (issue 22's
estimate_backbone_mm), in simulation where the true backbone is known.

The distance of a point to a polyline is the smallest over its segments of the distance to the
segment's closest point (a clipped projection), written here in a few numpy lines: trimesh's
proximity queries are for surfaces, and a k-d tree of sampled points would answer to the
sampling, not the curve.
"""

from __future__ import annotations

import numpy as np


def distances_to_polyline(points, polyline) -> np.ndarray:
    """(P,) distances of points (P, 3) to the polyline through (M, 3) vertices, M >= 2."""
    p = np.asarray(points, float)
    a = np.asarray(polyline, float)[:-1]
    ab = np.asarray(polyline, float)[1:] - a                       # (S, 3)
    length2 = np.maximum(np.einsum("sk,sk->s", ab, ab), 1e-30)
    t = np.clip(np.einsum("psk,sk->ps", p[:, None, :] - a[None], ab) / length2, 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]                   # (P, S, 3)
    return np.linalg.norm(p[:, None, :] - closest, axis=2).min(axis=1)


def mean_backbone_distance_m(estimated, true) -> float:
    """The mean distance between two backbones (polylines, (P, 3) and (M, 3), one frame), both
    ways: the mean of each one's points' distances to the other, averaged, so that a backbone
    too short is not close to a longer one only because it lies along it."""
    return 0.5 * (float(np.mean(distances_to_polyline(estimated, true)))
                  + float(np.mean(distances_to_polyline(true, estimated))))
