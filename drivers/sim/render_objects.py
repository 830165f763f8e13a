"""Drawing a task's objects (cups, a pot of rice, a drawer) and the gripper's jaws into the
simulated camera's frame: convex silhouettes at the depth of their nearest point, a cheap
stand-in for rasterising the meshes. A part of drivers.sim.render.SceneRenderer, which supplies
cam_T_base, intr and _draw_spheres."""

from __future__ import annotations

import cv2
import numpy as np

from core.camera_model import project, transform_points


def _slab(top_centre, side, axis, width, height, thickness) -> np.ndarray:
    """Corners (8, 3) of a box whose top edge is centred at top_centre, hanging down (+z) by
    height, width along side, extending thickness against axis."""
    face = np.array([top_centre + sx * side * width / 2 + np.array([0.0, 0.0, dz])
                     for sx in (-1, 1) for dz in (0.0, height)])
    return np.vstack([face, face - axis * thickness])


class TaskObjectsDrawing:
    def _draw_solid(self, color, depth, points_base, rgb):
        """The convex silhouette of points (M, 3) in the base frame, at the depth of its nearest
        point: a cheap stand-in for rasterising the mesh, enough for cups, a pot and a drawer."""
        pts = transform_points(self.cam_T_base, points_base)
        if np.any(pts[:, 2] <= 0.05):
            return None
        uv = project(pts, self.intr)
        hull = cv2.convexHull(np.round(uv).astype(np.int32))
        x, y, w, h = cv2.boundingRect(hull)
        x0, y0 = max(x, 0), max(y, 0)
        x1, y1 = min(x + w, self.intr.width), min(y + h, self.intr.height)
        if x0 >= x1 or y0 >= y1:
            return None
        mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillConvexPoly(mask, hull - [x0, y0], 1)
        z = float(pts[:, 2].min())
        region = depth[y0:y1, x0:x1]
        hit = mask.astype(bool) & (z < region)
        region[hit] = z
        # A vertical light gradient, so the solid does not read as a flat sticker.
        shade = np.linspace(1.05, 0.75, y1 - y0, dtype=np.float32)[:, None, None]
        tone = np.clip(np.asarray(rgb, np.float32)[None, None, :] * shade, 0, 255)
        tone = np.broadcast_to(tone, (y1 - y0, x1 - x0, 3))
        color[y0:y1, x0:x1][hit] = tone[hit].astype(np.uint8)
        return x0, y0, x1, y1

    @staticmethod
    def _ring(centre, axis, radius, n=20):
        axis = np.asarray(axis, float) / np.linalg.norm(axis)
        a = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
        a /= np.linalg.norm(a)
        b = np.cross(axis, a)
        t = np.linspace(0, 2 * np.pi, n, endpoint=False)
        return centre + radius * (np.outer(np.cos(t), a) + np.outer(np.sin(t), b))

    def _draw_objects(self, color, depth, objects):
        boxes = []
        for cup in objects.cups:
            pts = np.vstack([self._ring(cup.position_m, cup.up_m, cup.radius_bottom_m),
                             self._ring(cup.rim_centre(), cup.up_m, cup.radius_top_m)])
            boxes.append(self._draw_solid(color, depth, pts, cup.color_bgr))
            if cup.kind == "pot" and cup.rice > 0:
                fill = cup.position_m + cup.up_m * cup.height_m * min(0.9, 0.2 + cup.rice * 0.5)
                boxes.append(self._draw_solid(color, depth, self._ring(
                    fill, cup.up_m, cup.radius_top_m * 0.95), (190, 220, 235)))
        for drawer in objects.drawers:
            # The front hangs below the handle, which sits on its top edge (z is down).
            w, h = drawer.front_size_m
            side = np.cross(drawer.axis, [0.0, 0.0, 1.0])
            side /= max(np.linalg.norm(side), 1e-9)
            grip = drawer.grasp_point()
            down = np.array([0.0, 0.0, 0.006])
            cabinet_top = drawer.closed_handle_m + down - drawer.axis * 0.02
            boxes.append(self._draw_solid(color, depth, _slab(
                cabinet_top, side, drawer.axis, w, h, 0.15), (120, 90, 70)))
            # The drawer itself: its front where the handle is, its box back to the cabinet.
            boxes.append(self._draw_solid(color, depth, _slab(
                grip + down - drawer.axis * 0.01, side, drawer.axis, w, h,
                0.01 + drawer.opening_m), (170, 140, 110)))
            handle = np.array([grip + sx * side * 0.03 + sz * np.array([0, 0, 0.005])
                               for sx in (-1, 1) for sz in (-1, 1)])
            boxes.append(self._draw_solid(color, depth, handle, (40, 40, 40)))
        # The gripper: two dark jaws below the end effector, apart when open.
        pose = objects.gripper_pose
        gap = 0.008 if objects.gripper_closed else 0.02
        jaw_x = pose[:3, 0]
        centres = [pose[:3, 3] - pose[:3, 2] * f + sx * jaw_x * gap
                   for sx in (-1, 1) for f in (0.0, 0.01, 0.02)]
        boxes.append(self._draw_spheres(
            color, depth, transform_points(self.cam_T_base, np.array(centres)), 0.006,
            np.array([50, 50, 55], np.float32)))
        return [b for b in boxes if b is not None]
