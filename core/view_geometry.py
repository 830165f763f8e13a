"""Geometry of the 3-D view: the clickable camera-image plane and tube meshes of the backbone.

The camera image stands in the scene as a plane at distance D in front of the camera, sized
D W / fx by D H / fy and shifted for the principal point, so that pixel (u, v) sits exactly on
the ray through (u, v). A click gives a ray; its hit on that plane gives the pixel back.
"""

from __future__ import annotations

import numpy as np

from core.camera_model import Intrinsics


def image_plane(world_T_cam: np.ndarray, intr: Intrinsics, distance_m: float):
    """Pose and size of the image plane: (world_T_plane 4x4, width_m, height_m).

    The plane's frame has the camera's orientation (x right, y down, z along the view); its
    origin is the centre of the image rectangle."""
    w_m = distance_m * intr.width / intr.fx
    h_m = distance_m * intr.height / intr.fy
    # Pixel centres are at integers, so the image's edges are at -0.5 and W - 0.5 and the
    # rectangle's centre is pixel ((W - 1) / 2, (H - 1) / 2).
    centre = np.array([((intr.width - 1) / 2 - intr.cx) * distance_m / intr.fx,
                       ((intr.height - 1) / 2 - intr.cy) * distance_m / intr.fy, distance_m])
    out = world_T_cam.copy()
    out[:3, 3] = world_T_cam[:3, :3] @ centre + world_T_cam[:3, 3]
    return out, w_m, h_m


def ray_to_pixel(ray_origin_world, ray_direction_world, world_T_cam: np.ndarray,
                 intr: Intrinsics, distance_m: float):
    """The pixel (u, v) where a world ray meets the image plane, or None if it misses it."""
    o = np.asarray(ray_origin_world, float)
    d = np.asarray(ray_direction_world, float)
    if not (np.all(np.isfinite(o)) and np.all(np.isfinite(d))):
        return None
    r = world_T_cam[:3, :3]
    o_c = r.T @ (o - world_T_cam[:3, 3])
    d_c = r.T @ d
    if abs(d_c[2]) < 1e-12:
        return None
    t = (distance_m - o_c[2]) / d_c[2]
    if t <= 0:
        return None
    hit = o_c + t * d_c
    uv = np.array([hit[0] * intr.fx / distance_m + intr.cx,
                   hit[1] * intr.fy / distance_m + intr.cy])
    # The image's edges are at -0.5 and W - 0.5: a hit there is on the edge pixel.
    if not (-0.5 <= uv[0] <= intr.width - 0.5 and -0.5 <= uv[1] <= intr.height - 0.5):
        return None
    return np.clip(uv, 0.0, [intr.width - 1.0, intr.height - 1.0])


def tube_mesh(frames: np.ndarray, radius_m, sides: int = 16):
    """Vertices (M * sides, 3) and faces of a tube around backbone frames (M, 4, 4): rings in each
    frame's x-y plane, so the tube follows the arc's twist-free frames. radius_m: one, or (M,)
    one a frame (a tapered robot)."""
    m = len(frames)
    angles = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    ring = np.stack([np.cos(angles), np.sin(angles), np.zeros(sides)], axis=1)
    rings = ring[None] * np.broadcast_to(np.asarray(radius_m, float), (m,))[:, None, None]
    verts = np.einsum("mij,mkj->mki", frames[:, :3, :3], rings) + frames[:, None, :3, 3]
    i, k = np.meshgrid(np.arange(m - 1), np.arange(sides), indexing="ij")
    a = i * sides + k
    b = i * sides + (k + 1) % sides
    c = (i + 1) * sides + k
    d = (i + 1) * sides + (k + 1) % sides
    faces = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3),
                            np.stack([a, d, c], -1).reshape(-1, 3)])
    return verts.reshape(-1, 3).astype(np.float32), faces.astype(np.int32)
