"""Obstacles as trimesh meshes, with spheres and boxes as shorthands, and clearance queries.

Distances to a general mesh come from trimesh's proximity queries (closest point on the surface;
trimesh's signed distance is positive inside a mesh). A mesh's axis-aligned bounding box gives a
cheap lower bound first, so points far from every obstacle cost no mesh query. Spheres and boxes
keep their shape as a primitive as well, whose signed distance is closed-form (written here: it
is a few numpy lines, some 50x cheaper than the mesh query the solver would otherwise make at
every step); the mesh is kept for drawing and for anything that needs one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh


@dataclass(frozen=True)
class Primitive:
    """A sphere (half_extents_m None, radius_m) or a box (half_extents_m, in its frame) placed by
    pose (4x4, base <- primitive)."""

    pose: np.ndarray
    radius_m: float = 0.0
    half_extents_m: np.ndarray | None = None

    def signed_distance(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distances (M,), negative inside, and unit gradients (M, 3) of points (M, 3)."""
        rot, origin = self.pose[:3, :3], self.pose[:3, 3]
        local = (np.asarray(points, float) - origin) @ rot
        if self.half_extents_m is None:
            norm = np.linalg.norm(local, axis=1)
            direction = np.where(norm[:, None] > 1e-12, local / np.maximum(norm, 1e-12)[:, None],
                                 [0.0, 0.0, 1.0])
            return norm - self.radius_m, direction @ rot.T
        excess = np.abs(local) - self.half_extents_m
        outside = np.maximum(excess, 0.0)
        out_norm = np.linalg.norm(outside, axis=1)
        deepest = np.argmax(excess, axis=1)
        inside = np.minimum(excess[np.arange(len(local)), deepest], 0.0)
        sign = np.where(local >= 0.0, 1.0, -1.0)
        grad = np.where(out_norm[:, None] > 0.0,
                        outside * sign / np.maximum(out_norm, 1e-12)[:, None],
                        np.eye(3)[deepest] * sign)
        return out_norm + inside, grad @ rot.T

    def moved(self, a_T_b: np.ndarray) -> Primitive:
        return Primitive(np.asarray(a_T_b, float) @ self.pose, self.radius_m,
                         self.half_extents_m)


@dataclass
class Obstacle:
    """A closed mesh in the robot base frame (and its primitive, for spheres and boxes)."""

    mesh: trimesh.Trimesh
    name: str = "obstacle"
    _query: trimesh.proximity.ProximityQuery | None = field(default=None, repr=False)
    primitive: Primitive | None = None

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
    # The primitive is the sphere through the mesh's vertices: it holds the mesh, so distances
    # to it are never larger than to the mesh, or to the true sphere.
    bounding = float(np.max(np.linalg.norm(mesh.vertices - np.asarray(center_m, float), axis=1)))
    return Obstacle(mesh, name, primitive=Primitive(_translation(center_m), bounding))


def box(center_m, size_m, name: str = "box") -> Obstacle:
    mesh = trimesh.creation.box(extents=np.asarray(size_m, float))
    mesh.apply_translation(np.asarray(center_m, float))
    return Obstacle(mesh, name, primitive=Primitive(
        _translation(center_m), half_extents_m=0.5 * np.asarray(size_m, float)))


def _translation(center_m) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, 3] = np.asarray(center_m, float)
    return pose


def transformed(obstacle: Obstacle, a_T_b: np.ndarray) -> Obstacle:
    """The obstacle moved from frame b into frame a."""
    mesh = obstacle.mesh.copy()
    mesh.apply_transform(np.asarray(a_T_b, float))
    primitive = None if obstacle.primitive is None else obstacle.primitive.moved(a_T_b)
    return Obstacle(mesh, obstacle.name, primitive=primitive)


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
        if ob.primitive is not None:
            d, g = ob.primitive.signed_distance(pts)
            better = d < best
            best[better], grad[better] = d[better], g[better]
            continue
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
        if obstacle.primitive is not None:
            best = min(best, float(obstacle.primitive.signed_distance(pts)[0].min()))
            continue
        bound = _aabb_distance(pts, obstacle.mesh.bounds)
        order = np.argsort(bound, kind="stable")
        for start in range(0, len(order), 32):
            batch = order[start:start + 32]
            if bound[batch[0]] >= best:
                break
            d, _ = clearances(pts[batch], (obstacle,), horizon_m=np.inf)
            best = min(best, float(d.min()))
    return best
