"""How far the points a depth camera sees on a robot's body are from its tube, and how that
changes with the arcs: the residuals of markerless tracking's fit (issue 22; core.markerless_fit
is the fit).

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

from core.pcc import backbone_points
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


def closest_on_polyline(vertices, points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each point (P, 3): the index (P,) of the polyline's (V, 3) closest segment, the
    fraction t (P,) along it of the closest point, and that point (P, 3).

    The (P, S) squared distances are expanded into two matrix products rather than formed
    from (P, S, 3) differences: five times faster at 800 points and 36 segments, and at the
    robot's scale (0.1 m coordinates, 1 mm distances) the cancellation costs nothing that
    matters; the chosen segment's point is then computed directly."""
    p = np.asarray(points, float)
    a, ab = vertices[:-1], vertices[1:] - vertices[:-1]
    length2 = np.maximum(np.einsum("sk,sk->s", ab, ab), 1e-30)
    p_ab = p @ ab.T                                                   # (P, S)
    a_ab = np.einsum("sk,sk->s", a, ab)
    t = np.clip((p_ab - a_ab) / length2, 0.0, 1.0)
    pa2 = (np.einsum("pk,pk->p", p, p)[:, None] - 2.0 * (p @ a.T)
           + np.einsum("sk,sk->s", a, a)[None])                       # |p - a|^2
    gap2 = pa2 - 2.0 * t * (p_ab - a_ab) + t * t * length2
    seg = np.argmin(gap2, axis=1)
    ts = t[np.arange(len(p)), seg]
    return seg, ts, a[seg] + ts[:, None] * ab[seg]


def _radius_of_segments(body_radius_m, segments: int, samples: int) -> np.ndarray:
    """The body's radius at each segment (S,): one for all, or one a section (N,)."""
    radius = np.atleast_1d(np.asarray(body_radius_m, float))
    return np.full(segments, radius[0]) if radius.size == 1 else np.repeat(radius, samples)


def surface_distances(qs, points, body_radius_m, samples: int = SAMPLES_PER_SECTION
                      ) -> tuple[np.ndarray, np.ndarray]:
    """r (P,) m of tube_residuals without the Jacobian (a trial step's cost: a third), and the
    backbone segment (P,) each point is nearest (section k's are k*samples ... ), base first."""
    vertices = backbone_points(qs, samples)
    seg, _, c = closest_on_polyline(vertices, points)
    radius = _radius_of_segments(body_radius_m, len(vertices) - 1, samples)
    return np.sqrt(np.einsum("pk,pk->p", points - c, points - c)) - radius[seg], seg


def tube_residuals(qs, points, body_radius_m, samples: int = SAMPLES_PER_SECTION):
    """r (P,) m: each point's distance to the backbone less the body's radius (one, or (N,) one
    a section); J (P, 3N): dr/dq. points (P, 3) in the base frame."""
    vertices, vertex_jac = backbone_polyline(qs, samples)
    p = np.asarray(points, float)
    seg, ts, c = closest_on_polyline(vertices, p)
    d = p - c
    dist = np.maximum(np.sqrt(np.einsum("pk,pk->p", d, d)), 1e-12)
    n = d / dist[:, None]
    # n^T (blend of the segment's end Jacobians), without forming the (P, 3, 3N) blend.
    jc = ((1.0 - ts)[:, None] * np.einsum("pk,pkc->pc", n, vertex_jac[seg])
          + ts[:, None] * np.einsum("pk,pkc->pc", n, vertex_jac[seg + 1]))
    radius = _radius_of_segments(body_radius_m, len(vertices) - 1, samples)
    return dist - radius[seg], -jc
