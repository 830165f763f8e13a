"""Obstacle files (TOML): spheres, boxes and meshes, in the camera or the robot base frame.

    frame = "camera"            # or "base": the frame of every coordinate below
    [[sphere]]
    center_m = [0.05, 0.0, 0.65]
    radius_m = 0.03
    [[box]]
    center_m = [0.0, 0.2, 0.7]
    size_m = [0.3, 0.02, 0.3]
    [[mesh]]
    path = "shelf.stl"          # relative to this file; any format trimesh reads
    scale = 1.0
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import trimesh

from app.config import ConfigError, read_toml
from core import obstacles as ob

_KEYS = {"sphere": {"center_m", "radius_m", "name"}, "box": {"center_m", "size_m", "name"},
         "mesh": {"path", "scale", "name"}}


def _vector(value, key: str, n: int = 3) -> np.ndarray:
    if (not isinstance(value, list) or len(value) != n
            or not all(isinstance(v, int | float) and not isinstance(v, bool)
                       and math.isfinite(v) for v in value)):
        raise ConfigError(f"{key}: expected {n} finite numbers")
    return np.array(value, float)


def _positive(value, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
        raise ConfigError(f"{key}: must be a positive number")
    return float(value)


def load_obstacles(path: str | Path, base_T_cam: np.ndarray) -> tuple[ob.Obstacle, ...]:
    """Read an obstacle file; returns obstacles in the robot base frame."""
    path = Path(path)
    return parse_obstacles(read_toml(path), base_T_cam, path.parent, str(path))


def parse_obstacles(data: dict, base_T_cam, folder: Path, where: str = "obstacles"):
    unknown = set(data) - {"frame", *_KEYS}
    if unknown:
        raise ConfigError(f"{where}: unknown key {sorted(unknown)[0]} "
                          f"(known: frame, sphere, box, mesh)")
    frame = data.get("frame", "camera")
    if frame not in ("camera", "base"):
        raise ConfigError(f"{where}.frame: must be camera or base")
    out = []
    for kind, keys in _KEYS.items():
        entries = data.get(kind, [])
        if not isinstance(entries, list):
            raise ConfigError(f"{where}.{kind}: expected [[{kind}]] tables")
        for i, e in enumerate(entries):
            key = f"{where}.{kind}[{i}]"
            if not isinstance(e, dict):
                raise ConfigError(f"{key}: expected a table")
            extra = set(e) - keys
            if extra:
                raise ConfigError(f"{key}.{sorted(extra)[0]}: unknown key")
            name = str(e.get("name", f"{kind} {i + 1}"))
            if kind == "sphere":
                o = ob.sphere(_vector(e.get("center_m"), f"{key}.center_m"),
                              _positive(e.get("radius_m"), f"{key}.radius_m"), name)
            elif kind == "box":
                o = ob.box(_vector(e.get("center_m"), f"{key}.center_m"),
                           np.array([_positive(v, f"{key}.size_m")
                                     for v in _vector(e.get("size_m"), f"{key}.size_m")]), name)
            else:
                if not isinstance(e.get("path"), str):
                    raise ConfigError(f"{key}.path: expected a file name")
                try:
                    mesh = trimesh.load_mesh(folder / e["path"])
                except (OSError, ValueError) as exc:
                    raise ConfigError(f"{key}.path: cannot read {e['path']}: {exc}") from exc
                if not isinstance(mesh, trimesh.Trimesh) or not mesh.is_watertight:
                    raise ConfigError(f"{key}.path: {e['path']} is not one closed mesh")
                mesh.apply_scale(_positive(e.get("scale", 1.0), f"{key}.scale"))
                o = ob.Obstacle(mesh, name)
            out.append(ob.transformed(o, base_T_cam) if frame == "camera" else o)
    return tuple(out)
