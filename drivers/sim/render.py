"""Rendering of the simulated RGB-D camera with OpenCV and numpy: a z-buffered software rasteriser.

The robot body is a sphere-swept tube along the true backbone (shaded spheres from a sprite cache,
light and dark rings like the Yoshimura creases), each section tip carries a printed ArUco marker
(a textured plane on the body surface, warped with cv2.warpPerspective), and the static world
(a wall, a table, the mounting bar) is rendered once. Colour gets sensor noise; depth gets a
RealSense-like error that grows with Z^2, 1 mm quantisation and holes (dropout and edges).

Hand-written because no listed library rasterises with a depth buffer on the CPU; OpenCV does the
2-D work (warps, noise), numpy the per-pixel depth test.

Speed: a frame redraws only its dirty box (what the robot, the markers and the objects cover, and
what they covered last frame) on persistent buffers. Sensor noise is drawn fresh inside the box;
outside it, the frame is one of a few noisy renderings of the static background made at start,
so every pixel still carries noise and holes, but the static scene costs a copy.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import cv2
import numpy as np

from core.backbone import Backbone, pcc_backbone
from core.camera_model import Intrinsics, project, transform_points
from core.markers import MarkerLayout
from core.perception import ARUCO_DICTIONARY  # print the markers the detector reads
from drivers.sim.render_cable import draw_cable_across
from drivers.sim.render_objects import TaskObjectsDrawing
from drivers.sim.sensor_noise import NoiseSettings, SensorNoise
from drivers.sim.sphere_raster import nearest_sphere_hits, shade_sphere_hits

_MARKER_CELLS = 6          # 4x4 bits + a black border cell each side
_QUIET_CELLS = 1           # white margin printed around the black border, in cells
_TEXTURE_PX_PER_CELL = 16
_BACKGROUND_BANK = 4       # noisy renderings of the static scene, one picked per frame


@dataclass(frozen=True)
class RenderParams:
    body_radius_m: float | tuple = 0.025             # one, or one a section (a tapered robot)
    marker_size_m: float = 0.03                      # side of the black square
    marker_offset_m: tuple = (0.0, 0.035, 0.0)       # in the tip frame: (3,), or (N, 3)
    extra_markers: tuple = ()          # ((section, offset (3,), normal (3,)), ...): ids N, N+1..
    image_noise_std: float = 2.0                     # colour noise, grey levels
    depth_subpixel_std: float = 0.08                 # disparity noise (px): sigma_Z = Z^2 s/(f b)
    depth_baseline_m: float = 0.05                   # stereo baseline of a D435
    depth_correlated_std: float = 1.0                # low-frequency error, in units of sigma_Z
    depth_dropout: float = 0.01                      # fraction of pixels with no depth
    depth_edge_holes: float = 0.5                    # chance of a hole at a depth edge pixel
    depth_flying_pixels: float = 0.0                 # ... of a depth between its sides'
    depth_scale_m: float = 0.001                     # z16 units
    sphere_spacing_m: float = 0.008                  # < a third of the radius: a smooth tube
    wall_distance_m: float = 1.6
    table_height_below_base_m: float = 0.58    # the task worlds set their own table
    marker_occlusion_rate: float = 0.0         # frames in which a cable crosses one marker
    draw_markers: bool = True                  # False: the body alone (markerless tracking)
    body_occlusion_rate: float = 0.0           # frames in which a cable crosses the body
    seed: int = 0


def noise_settings(params: RenderParams) -> NoiseSettings:
    return NoiseSettings(params.image_noise_std, params.depth_subpixel_std,
                         params.depth_baseline_m, params.depth_correlated_std,
                         params.depth_dropout, params.depth_edge_holes, params.depth_scale_m,
                         params.depth_flying_pixels)


@dataclass(frozen=True)
class PreparedNoise:
    """A noise setting ready to swap in (SceneRenderer.prepare_noise)."""
    params: RenderParams
    noise: SensorNoise
    noisy_color: list
    noisy_depth: list


class SceneRenderer(TaskObjectsDrawing):
    """Renders (colour BGR uint8, depth uint16) frames of the robot for a camera at a fixed pose."""

    def __init__(self, intrinsics: Intrinsics, cam_T_base: np.ndarray, sections: int,
                 params: RenderParams = RenderParams()):
        self.intr = intrinsics
        self.cam_T_base = np.asarray(cam_T_base, float)
        self.params = params
        self.sections = sections
        self._rng = np.random.default_rng(params.seed)
        self._settings_made = 0          # noise settings prepared: each draws its own numbers
        h, w = intrinsics.height, intrinsics.width
        # Unit-Z ray for every pixel (x/z, y/z), used for plane depths.
        self._ray_x = ((np.arange(w) - intrinsics.cx) / intrinsics.fx).astype(np.float32)
        self._ray_y = ((np.arange(h) - intrinsics.cy) / intrinsics.fy).astype(np.float32)
        self._ray_a = 1.0 + self._ray_x[None, :] ** 2 + self._ray_y[:, None] ** 2   # |ray|^2
        self._ray_inv_a = 1.0 / self._ray_a
        self._layout = MarkerLayout.of(sections, params.marker_offset_m, params.extra_markers)
        self._textures = [self._marker_texture(i) for i in range(self._layout.count)]
        self._background_color, self._background_depth = self._render_background()
        self._noise = SensorNoise(intrinsics, noise_settings(params), self._rng)
        self._color_work = self._background_color.copy()
        self._depth_work = self._background_depth.copy()
        self._last_dirty = (0, 0, 0, 0)
        self._make_noisy_backgrounds()

    def _make_noisy_backgrounds(self) -> None:
        self._noisy_color, self._noisy_depth = self._noisy_backgrounds(self._noise)

    def _noisy_backgrounds(self, noise: SensorNoise):
        full = (0, 0, self.intr.width, self.intr.height)
        return ([noise.add_color_noise(self._background_color, full)
                 for _ in range(_BACKGROUND_BANK)],
                [noise.depth_to_sensor(self._background_depth, full)
                 for _ in range(_BACKGROUND_BANK)])

    def prepare_noise(self, image_noise_std: float | None = None,
                      depth_subpixel_std: float | None = None) -> PreparedNoise:
        """A new sensor noise setting, built on the caller's thread (~0.2 s; random numbers of
        its own, nothing of the renderer's touched): apply_noise() swaps it in between frames.
        None: as now."""
        changes = {k: v for k, v in (("image_noise_std", image_noise_std),
                                     ("depth_subpixel_std", depth_subpixel_std)) if v is not None}
        params = dataclasses.replace(self.params, **changes)
        self._settings_made += 1
        now = self._noise
        noise = SensorNoise(self.intr, noise_settings(params),
                            np.random.default_rng([params.seed, self._settings_made]),
                            now.color_bank if params.image_noise_std
                            == now.settings.image_noise_std else None)
        return PreparedNoise(params, noise, *self._noisy_backgrounds(noise))

    def apply_noise(self, prepared: PreparedNoise) -> None:
        """From the thread that renders, between frames: a cheap swap."""
        self.params, self._noise = prepared.params, prepared.noise
        self._noisy_color, self._noisy_depth = prepared.noisy_color, prepared.noisy_depth

    def set_noise(self, image_noise_std: float | None = None,
                  depth_subpixel_std: float | None = None) -> None:
        """prepare_noise and apply_noise at once, on the thread that renders."""
        self.apply_noise(self.prepare_noise(image_noise_std, depth_subpixel_std))

    # ------------------------------------------------------------------ assets

    def _marker_texture(self, marker_id: int) -> np.ndarray:
        dictionary = cv2.aruco.getPredefinedDictionary(ARUCO_DICTIONARY)
        px = _MARKER_CELLS * _TEXTURE_PX_PER_CELL
        marker = cv2.aruco.generateImageMarker(dictionary, marker_id, px)
        q = _QUIET_CELLS * _TEXTURE_PX_PER_CELL
        return cv2.copyMakeBorder(marker, q, q, q, q, cv2.BORDER_CONSTANT, value=255)

    def _render_background(self):
        p, intr = self.params, self.intr
        h, w = intr.height, intr.width
        rng = np.random.default_rng(p.seed + 1)
        depth = np.full((h, w), p.wall_distance_m, np.float32)
        color = np.empty((h, w, 3), np.float32)
        # Wall: warm grey with a vertical light gradient and faint panel seams.
        grad = np.linspace(1.05, 0.85, h, dtype=np.float32)[:, None]
        color[:] = np.array([168, 176, 182], np.float32) * grad[..., None]
        for x in range(90, w, 260):
            color[:, x:x + 2] *= 0.9
        # A few posters / shelves on the wall for texture.
        for _ in range(5):
            x0, y0 = int(rng.integers(0, w - 200)), int(rng.integers(0, h // 2))
            cw, ch = int(rng.integers(80, 200)), int(rng.integers(40, 140))
            tint = rng.uniform(80, 220, 3).astype(np.float32)
            color[y0:y0 + ch, x0:x0 + cw] = tint
        # Table top: horizontal plane below the base, seen where its ray hits before the wall.
        base_in_cam = self.cam_T_base[:3, 3]
        down = self.cam_T_base[:3, 2]
        table_point = base_in_cam + down * p.table_height_below_base_m
        normal = -down
        rays = np.stack(np.broadcast_arrays(self._ray_x[None, :], self._ray_y[:, None],
                                            np.float32(1.0)), axis=-1)
        denom = rays @ normal.astype(np.float32)
        with np.errstate(divide="ignore", invalid="ignore"):
            z_table = (table_point @ normal) / denom
        table = (z_table > 0.2) & (z_table < depth)
        depth[table] = z_table[table]
        wood = np.array([70, 110, 150], np.float32)
        stripes = 1.0 + 0.06 * np.sin(self._ray_x[None, :] * 60.0 * np.ones((h, 1), np.float32))
        color[table] = (wood * stripes[table][:, None])
        color = np.clip(color, 0, 255).astype(np.uint8)
        # Mounting bar: a dark horizontal rod through the base, along base x.
        bar_r = 0.012
        xs = np.arange(-0.8, 0.8, bar_r * 0.7)
        centres = base_in_cam + np.outer(xs, self.cam_T_base[:3, 0]) - down * bar_r
        self._draw_spheres(color, depth, centres, bar_r, np.array([60, 60, 66], np.float32))
        return color, depth

    # ------------------------------------------------------------------ rasterising

    def _radii(self, backbone: Backbone, arc_m: np.ndarray):
        """The body's radius at every backbone point: one number, or each point its section's
        (the sections end where the backbone passes nearest their tips)."""
        radius = self.params.body_radius_m
        if np.ndim(radius) == 0:
            return radius
        tips = backbone.tip_poses[:, :3, 3]
        ends = arc_m[np.argmin(np.linalg.norm(backbone.points_m[None] - tips[:, None], axis=2),
                               axis=1)]
        section = np.minimum(np.searchsorted(ends, arc_m), len(ends) - 1)
        return np.asarray(radius, float)[section]

    def _draw_spheres(self, color, depth, centres_cam, radius_m, rgb, ring_phase=None):
        """Z-buffered shaded spheres. centres_cam (M, 3); radius_m: one or (M,); rgb: base
        colour (3,) float; ring_phase (M,) bool: darker crease rings. Returns the box
        [x0, y0, x1, y1] drawn into.

        Each pixel's depth is where its ray meets the sphere, in perspective: a flat sprite
        (the sphere's relief along the optical axis, its disk of rounded pixel radius) put the
        body's surface up to 3 mm off, which the markerless fit read as shape. The depth test
        runs sphere by sphere and remembers which sphere is in front; the shade is computed
        once at the end, from that sphere's normal (both compiled: drivers.sim.sphere_raster)."""
        intr = self.intr
        h, w = depth.shape
        c = np.asarray(centres_cam, float)
        front = c[:, 2] > 0.05
        empty = [w, h, 0, 0]
        if not front.any():
            return empty
        index = np.flatnonzero(front)
        z = c[front, 2]
        radii = np.broadcast_to(np.asarray(radius_m, float), (len(c),))[front]
        ui, vi = project(c[front], intr).T
        # The box holds the perspective silhouette, a little wider than r f / z off the axis.
        r_px = np.ceil(intr.fx * radii / np.sqrt(np.maximum(z * z - radii * radii, 1e-12))
                       * (1.0 + np.hypot(ui - intr.cx, vi - intr.cy) / intr.fx * 0.5)) + 1
        x0 = np.maximum(np.floor(ui - r_px), 0).astype(int)
        x1 = np.minimum(np.ceil(ui + r_px) + 1, w).astype(int)
        y0 = np.maximum(np.floor(vi - r_px), 0).astype(int)
        y1 = np.minimum(np.ceil(vi + r_px) + 1, h).astype(int)
        keep = (intr.fx * radii / z >= 1) & (x0 < x1) & (y0 < y1)
        if not keep.any():
            return empty
        bx0, by0 = int(x0[keep].min()), int(y0[keep].min())
        bx1, by1 = int(x1[keep].max()), int(y1[keep].max())
        winner = np.full((by1 - by0, bx1 - bx0), -1, np.int32)      # the sphere in front
        cf = c[front].astype(np.float32)
        nearest_sphere_hits(self._ray_x, self._ray_y, self._ray_a, self._ray_inv_a, cf,
                            radii, np.flatnonzero(keep), x0, x1, y0, y1, depth, winner,
                            bx0, by0)
        light = np.array([-0.35, -0.55, -0.76], np.float32)
        light /= np.linalg.norm(light)
        tones = np.ones(len(cf), np.float32) if ring_phase is None else np.where(
            np.asarray(ring_phase, bool)[index], np.float32(0.9), np.float32(1.0))
        shade_sphere_hits(self._ray_x, self._ray_y, depth, winner, bx0, by0, cf, radii, tones,
                          light, np.asarray(rgb, np.float32), color)
        return [bx0, by0, bx1, by1]

    def _draw_marker(self, color, depth, base_T_tip, marker_id):
        p, intr = self.params, self.intr
        cam_T_tip = self.cam_T_base @ base_T_tip
        rot = cam_T_tip[:3, :3]
        offset = self._layout.offsets[marker_id]
        local_normal = self._layout.normals[marker_id]
        centre = transform_points(cam_T_tip, offset)
        normal = rot @ local_normal
        if normal @ (-centre) <= 0.1 * np.linalg.norm(centre):
            return  # faces away from the camera (or nearly edge-on): not visible
        # The printed square's axes: the tip's x made square to the normal (its y if the
        # normal is near x), and down = right x normal (a tip-ring marker: x and z).
        hint = np.array([1.0, 0.0, 0.0]) if abs(local_normal[0]) < 0.9 else np.array([0, 1.0, 0])
        right_local = hint - local_normal * (hint @ local_normal)
        right_local /= np.linalg.norm(right_local)
        right, down = rot @ right_local, rot @ np.cross(right_local, local_normal)
        half = 0.5 * p.marker_size_m * (_MARKER_CELLS + 2 * _QUIET_CELLS) / _MARKER_CELLS
        corners = np.array([centre + half * (-right - down), centre + half * (right - down),
                            centre + half * (right + down), centre + half * (-right + down)])
        if np.any(corners[:, 2] <= 0.05):
            return
        uv = project(corners, intr).astype(np.float32)
        inner = _QUIET_CELLS / (_MARKER_CELLS + 2 * _QUIET_CELLS)   # quiet margin -> black edge
        self._black_corners = uv + (uv[[2, 3, 0, 1]] - uv) * inner
        x0, y0 = np.floor(uv.min(axis=0)).astype(int)
        x1, y1 = np.ceil(uv.max(axis=0)).astype(int) + 1
        x0, y0 = max(x0, 0), max(y0, 0)
        x1, y1 = min(x1, intr.width), min(y1, intr.height)
        if x0 >= x1 or y0 >= y1:
            return
        tex = self._textures[marker_id]
        n = tex.shape[0]
        # Texture pixel centres are at integers, so its outer edges are at -0.5 and n - 0.5.
        src = np.array([[0, 0], [n, 0], [n, n], [0, n]], np.float32) - 0.5
        homography = cv2.getPerspectiveTransform(src, uv - np.array([x0, y0], np.float32))
        size = (x1 - x0, y1 - y0)
        warped = cv2.warpPerspective(tex, homography, size, flags=cv2.INTER_AREA,
                                     borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        inside = cv2.warpPerspective(np.full_like(tex, 255), homography, size,
                                     flags=cv2.INTER_NEAREST, borderValue=0) > 127
        # Plane depth along each pixel's ray: Z = (n . c) / (n . [x/z, y/z, 1]).
        rx = self._ray_x[x0:x1][None, :]
        ry = self._ray_y[y0:y1][:, None]
        z_plane = (normal @ centre) / (normal[0] * rx + normal[1] * ry + normal[2])
        region = depth[y0:y1, x0:x1]
        hit = inside & (z_plane < region) & (z_plane > 0)
        region[hit] = z_plane[hit]
        # Printed paper under the scene light: a little darker than pure white.
        facing = float(normal @ (-centre) / np.linalg.norm(centre))
        tone = (0.55 + 0.4 * facing) * warped[hit].astype(np.float32)
        color[y0:y1, x0:x1][hit] = np.clip(tone + 8.0, 0, 255)[:, None].astype(np.uint8)
        return x0, y0, x1, y1

    def _draw_occluder(self, color, depth, box, black_corners) -> None:
        """A light cable (or a finger), 3 cm in front of a marker, across one corner of its black
        square: the border is cut, so the marker is not found in this frame. (A dark one would
        merge with the border and hide nothing from the detector.)"""
        x0, y0, x1, y1 = box
        c = black_corners - np.array([x0, y0], np.float32)
        k = int(self._rng.integers(4))
        corner, along, across = c[k], c[(k + 1) % 4] - c[k], c[(k + 3) % 4] - c[k]
        a = corner + along * self._rng.uniform(0.2, 0.4)
        b = corner + across * self._rng.uniform(0.2, 0.4)
        side = float(np.linalg.norm(along))
        mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.line(mask, tuple(int(v) for v in np.rint(a)), tuple(int(v) for v in np.rint(b)), 1,
                 thickness=max(3, int(side / 8)))
        region = depth[y0:y1, x0:x1]
        z = float(region.min()) - 0.03
        hit = mask.astype(bool) & (z < region)
        region[hit] = z
        color[y0:y1, x0:x1][hit] = (175, 190, 215)

    # ------------------------------------------------------------------ frames

    def render(self, shape, objects=None) -> tuple[np.ndarray, np.ndarray]:
        """Colour (H, W, 3) uint8 BGR and depth (H, W) uint16 (0 = no depth) of the true shape:
        a core.backbone.Backbone from any plant, or PCC bend coordinates (N, 3). The world's
        objects (drivers.sim.objects.TaskObjects) are drawn too, if given. The arrays are new
        each frame: callers may keep them."""
        p = self.params
        spacing = min(p.sphere_spacing_m, float(np.min(p.body_radius_m)) / 3)
        backbone = (shape if isinstance(shape, Backbone)
                    else pcc_backbone(shape, spacing)).resampled(spacing)
        color, depth = self._color_work, self._depth_work
        x0, y0, x1, y1 = self._last_dirty      # what last frame drew over the background
        color[y0:y1, x0:x1] = self._background_color[y0:y1, x0:x1]
        depth[y0:y1, x0:x1] = self._background_depth[y0:y1, x0:x1]
        boxes = [] if objects is None else self._draw_objects(color, depth, objects)
        centres = transform_points(self.cam_T_base, backbone.points_m)
        # Yoshimura-like crease rings, every ~12 mm of arc, so the body reads as origami.
        arc = backbone.arc_length_m()
        rings = (np.floor(arc / 0.012).astype(int) % 2) == 1
        boxes.append(self._draw_spheres(color, depth, centres, self._radii(backbone, arc),
                                        np.array([205, 222, 232], np.float32), rings))
        if p.body_occlusion_rate and self._rng.random() < p.body_occlusion_rate:
            box = draw_cable_across(color, depth, centres, self._radii(backbone, arc),
                                    self.intr, self._rng)
            boxes += [] if box is None else [box]
        markers = []
        for m, k in enumerate(self._layout.sections if p.draw_markers else ()):
            box = self._draw_marker(color, depth, backbone.tip_poses[k], m)
            if box is not None:
                markers.append((box, self._black_corners))
        if markers and p.marker_occlusion_rate and self._rng.random() < p.marker_occlusion_rate:
            self._draw_occluder(color, depth, *markers[int(self._rng.integers(len(markers)))])
        boxes += [box for box, _ in markers]
        h, w = depth.shape
        dirty = (max(min(b[0] for b in boxes), 0), max(min(b[1] for b in boxes), 0),
                 min(max(b[2] for b in boxes), w), min(max(b[3] for b in boxes), h))
        if dirty[0] >= dirty[2] or dirty[1] >= dirty[3]:
            dirty = (0, 0, 0, 0)
        self._last_dirty = dirty
        k = int(self._rng.integers(_BACKGROUND_BANK))
        out_color, out_depth = self._noisy_color[k].copy(), self._noisy_depth[k].copy()
        x0, y0, x1, y1 = dirty
        if x0 < x1:
            out_color[y0:y1, x0:x1] = self._noise.add_color_noise(color, dirty)
            out_depth[y0:y1, x0:x1] = self._noise.depth_to_sensor(depth, dirty)
        return out_color, out_depth

