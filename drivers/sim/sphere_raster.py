"""The z-buffer pass of the simulated camera's spheres: where each pixel's ray first meets a
sphere, in perspective, and which sphere that is.

numba, because the robot's body is some 40-60 overlapping spheres a frame (a sphere-swept tube),
each covering a box of a few thousand pixels: done as numpy passes a sphere, the Python overhead
of ~15 small array operations a sphere made this one loop most of a frame's render (5 of 9 ms).
One compiled pass over the same boxes does the same arithmetic in float32, in the same order, and
releases the GIL (the app's other threads run beside a render).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def nearest_sphere_hits(ray_x, ray_y, ray_a, ray_inv_a, centres, radii, order, x0, x1, y0, y1,
                        depth, winner, bx0, by0):
    """Z-buffer the spheres `order` into depth, in place.

    ray_x (W,), ray_y (H,) float32: a pixel's ray is (ray_x[u], ray_y[v], 1) in the camera
    frame; ray_a, ray_inv_a (H, W) float32: |ray|^2 and its inverse. centres (M, 3) float32 m in
    the camera frame, radii (M,) float64 m; order (K,) int: the spheres to draw, in this order;
    x0, x1, y0, y1 (M,) int: each sphere's pixel box [x0, x1) x [y0, y1). depth (H, W) float32
    m (Z along the optical axis): a pixel takes a sphere's depth where it is nearer; winner
    (bh, bw) int32, the box at (bx0, by0): the index of the sphere that set the pixel's depth.

    The ray Z (rx, ry, 1) meets |p - c| = r where a Z^2 - 2 b Z + (|c|^2 - r^2) = 0, a = |ray|^2,
    b = ray . c: the near root Z = (b - sqrt(b^2 - a (|c|^2 - r^2))) / a; a negative
    discriminant is a ray that misses."""
    for k in range(order.shape[0]):
        i = order[k]
        cx = centres[i, 0]
        cy = centres[i, 1]
        cz = centres[i, 2]
        # |c|^2 in float32, less r^2 in float64, as one float32 (numpy's promotion, kept).
        c0 = np.float32(np.float64(cx * cx + cy * cy + cz * cz) - radii[i] * radii[i])
        for v in range(y0[i], y1[i]):
            ry = ray_y[v]
            byc = ry * cy
            for u in range(x0[i], x1[i]):
                b = byc + (ray_x[u] * cx + cz)
                disc = ray_a[v, u] * (-c0) + b * b
                if not disc >= 0:
                    continue
                z = (b - np.sqrt(disc)) * ray_inv_a[v, u]
                if z < depth[v, u]:
                    depth[v, u] = z
                    winner[v - by0, u - bx0] = i


@numba.njit(cache=True, nogil=True)
def shade_sphere_hits(ray_x, ray_y, depth, winner, bx0, by0, centres, radii, tones, light, rgb,
                      color):
    """Shade the pixels the spheres won (nearest_sphere_hits), in place: Lambert from `light`
    (3,) float32 unit, toward the light, on the winning sphere's normal, 0.35 ambient, times the
    sphere's tone (M,) float32; color (H, W, 3) uint8 gets tone x rgb (3,) float32, truncated.
    The other arguments as nearest_sphere_hits'."""
    for v in range(winner.shape[0]):
        for u in range(winner.shape[1]):
            i = winner[v, u]
            if i < 0:
                continue
            z = depth[v + by0, u + bx0]
            r = np.float32(radii[i])
            nx = (ray_x[u + bx0] * z - centres[i, 0]) / r
            ny = (ray_y[v + by0] * z - centres[i, 1]) / r
            nz = (z - centres[i, 2]) / r
            lambert = nx * light[0] + ny * light[1] + nz * light[2]
            if lambert < 0:
                lambert = np.float32(0.0)
            elif lambert > 1:
                lambert = np.float32(1.0)
            shade = np.float32((np.float32(0.35) + np.float32(0.65) * lambert) * tones[i])
            for ch in range(3):
                color[v + by0, u + bx0, ch] = np.uint8(shade * rgb[ch])
