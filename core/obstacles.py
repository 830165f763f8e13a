"""Obstacles as trimesh meshes, with spheres and boxes as shorthands, and clearance queries.

Distances come from trimesh's proximity queries (closest point on the surface; trimesh's signed
distance is positive inside a mesh). A mesh's axis-aligned bounding box gives a cheap lower bound
first, so points far from every obstacle cost no mesh query.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh


@dataclass
class Obstacle:
    """A closed mesh in the robot base frame."""

    mesh: trimesh.Trimesh
    name: str = "obstacle"
    _query: trimesh.proximity.ProximityQuery | None = field(default=None, repr=False)

    @property
    def query(self) -> trimesh.proximity.ProximityQuery:
        if self._query is None:
            self._query = trimesh.proximity.ProximityQuery(self.mesh)
        return self._query


def sphere(center_m, radius_m: float, name: str = "sphere") -> Obstacle:
    """An icosphere scaled so that its faces circumscribe the true sphere: distances to it are
    never larger than to the sphere (conservative by < 2 % of the radius), and its 320 faces keep
    the proximity queries fast."""
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    inscribed = float(np.min(np.abs(np.sum(mesh.face_normals * mesh.triangles[:, 0], axis=1))))
    mesh.apply_scale(radius_m / inscribed)
    mesh.apply_translation(np.asarray(center_m, float))
    return Obstacle(mesh, name)


def box(center_m, size_m, name: str = "box") -> Obstacle:
    mesh = trimesh.creation.box(extents=np.asarray(size_m, float))
    mesh.apply_translation(np.asarray(center_m, float))
    return Obstacle(mesh, name)


def transformed(obstacle: Obstacle, a_T_b: np.ndarray) -> Obstacle:
    """The obstacle moved from frame b into frame a."""
    mesh = obstacle.mesh.copy()
    mesh.apply_transform(np.asarray(a_T_b, float))
    return Obstacle(mesh, obstacle.name)


def _aabb_distance(points: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Distance (M,) from points to an axis-aligned box (0 inside); a lower bound for the mesh."""
    gap = np.maximum(bounds[0] - points, 0.0) + np.maximum(points - bounds[1], 0.0)
    return np.linalg.norm(gap, axis=1)


def clearances(points, obstacles, horizon_m: float):
    """Signed distance of each point to the nearest obstacle surface (negative inside) and the
    unit direction that increases it, (M,) and (M, 3). Points farther than horizon_m from every
    obstacle's bounding box get the box distance (a lower bound) and the box's outward direction.
    """
    pts = np.asarray(points, float)
    best = np.full(len(pts), np.inf)
    grad = np.zeros((len(pts), 3))
    for ob in obstacles:
        bounds = ob.mesh.bounds
        box_d = _aabb_distance(pts, bounds)
        near = box_d <= horizon_m
        far = ~near & (box_d < best)
        if np.any(far):
            centre = bounds.mean(axis=0)
            away = pts[far] - np.clip(pts[far], bounds[0], bounds[1])
            away_norm = np.linalg.norm(away, axis=1, keepdims=True)
            fallback = pts[far] - centre
            direction = np.where(away_norm > 0, away / np.maximum(away_norm, 1e-12), fallback)
            grad[far] = direction / np.maximum(np.linalg.norm(direction, axis=1, keepdims=True),
                                               1e-12)
            best[far] = box_d[far]
        if np.any(near):
            idx = np.flatnonzero(near)
            closest, dist, _ = ob.query.on_surface(pts[idx])
            inside = ob.mesh.contains(pts[idx])
            signed = np.where(inside, -dist, dist)
            better = signed < best[idx]
            idx, signed, closest = idx[better], signed[better], closest[better]
            inside = inside[better]
            direction = pts[idx] - closest
            direction[inside] *= -1.0
            norm = np.linalg.norm(direction, axis=1, keepdims=True)
            direction = direction / np.maximum(norm, 1e-12)
            best[idx] = signed
            grad[idx] = direction
    return best, grad


def min_clearance(points, obstacles) -> float | None:
    """Smallest signed distance of any point to any obstacle (m); None without obstacles.

    Exact (trimesh) distances are computed only for points whose bounding-box lower bound could
    still beat the best exact distance found so far, nearest boxes first."""
    if not obstacles:
        return None
    pts = np.asarray(points, float)
    best = np.inf
    for obstacle in obstacles:
        bound = _aabb_distance(pts, obstacle.mesh.bounds)
        order = np.argsort(bound, kind="stable")
        for start in range(0, len(order), 32):
            batch = order[start:start + 32]
            if bound[batch[0]] >= best:
                break
            d, _ = clearances(pts[batch], (obstacle,), horizon_m=np.inf)
            best = min(best, float(d.min()))
    return best
