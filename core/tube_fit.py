"""How far the points a depth camera sees on a robot's body are from its tube, and how that
changes with the arcs: the residuals of markerless tracking's fit (issue 22; core.markerless_fit
is the fit; the loop still tracks markers).

A soft continuum robot is a tube of radius body_radius_m about its backbone, so a point p the
depth camera sees on its body should lie at that distance from the backbone c(q):
    r(q) = |p - c*(q)| - rho,   c* the backbone's point closest to p,
and by the envelope theorem dr/dq = -n^T dc/dq at c* (n the unit vector from c* to p): the
closest point's own motion along the backbone does not change the distance to first order.
The backbone is the polyline through points sampled along each arc, with their Jacobians
(core.shape_jacobian.backbone_point_jacobians_bend); c* is the closest point of that polyline
and its Jacobian the linear blend of its segment's ends.

These are the residuals and their Jacobian for the least-squares fit: the surface distance
alone cannot see where one section ends on a tube of one curvature, nor (where the end is
hidden) how long a backbone is. A first try at the fit, with a term pulling every backbone
point towards the points (its "coverage"), also pulled the parts the camera cannot see (a
stretch along its line of sight, a cable's shadow) and came within 1.8-5 mm of the tips;
core.markerless_fit takes only the points near the predicted tube and leans on the motors'
section lengths instead.
"""

from __future__ import annotations

import numpy as np

from core.shape_jacobian import backbone_point_jacobians_bend

SAMPLES_PER_SECTION = 24


def backbone_polyline(qs, samples: int = SAMPLES_PER_SECTION) -> tuple[np.ndarray, np.ndarray]:
    """The backbone's vertices (N*samples + 1, 3), base first, and their Jacobians
    (N*samples + 1, 3, 3N) in bend coordinates (the base's: zero)."""
    qs = np.atleast_2d(np.asarray(qs, float))
    fractions = np.arange(1, samples + 1) / samples
    points, jac = backbone_point_jacobians_bend(qs, fractions)
    return (np.vstack([np.zeros((1, 3)), points]),
            np.concatenate([np.zeros((1, 3, 3 * len(qs))), jac]))


def tube_residuals(qs, points, body_radius_m: float, samples: int = SAMPLES_PER_SECTION,
                   polyline=None):
    """r (P,) m: each point's distance to the backbone less the body's radius; J (P, 3N):
    dr/dq. points (P, 3) in the base frame; polyline: backbone_polyline(qs, samples) if the
    caller has it already."""
    vertices, vertex_jac = backbone_polyline(qs, samples) if polyline is None else polyline
    p = np.asarray(points, float)
    a, ab = vertices[:-1], vertices[1:] - vertices[:-1]
    length2 = np.maximum(np.einsum("sk,sk->s", ab, ab), 1e-30)
    t = np.clip(np.einsum("psk,sk->ps", p[:, None, :] - a[None], ab) / length2, 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]                       # (P, S, 3)
    gap = np.linalg.norm(p[:, None, :] - closest, axis=2)
    seg = np.argmin(gap, axis=1)
    rows = np.arange(len(p))
    ts = t[rows, seg]
    c = closest[rows, seg]
    d = p - c
    dist = np.maximum(np.linalg.norm(d, axis=1), 1e-12)
    n = d / dist[:, None]
    jc = ((1.0 - ts)[:, None, None] * vertex_jac[seg]
          + ts[:, None, None] * vertex_jac[seg + 1])                   # (P, 3, 3N)
    return dist - body_radius_m, -np.einsum("pk,pkc->pc", n, jc)
