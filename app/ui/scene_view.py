"""The app's 3-D scene (viser): the camera and its live image as a clickable backdrop behind the
robot, the mounting bar, the estimated shape as a tube, the reference ghost and the goal, the
3-D goal gizmo, and the task world's objects. The initial view is through the camera."""

from __future__ import annotations

import math
import threading

import numpy as np

from core.camera_model import transform_points
from core.pcc import frames_along_backbone
from core.rotations import make_transform, matrix_to_wxyz
from core.view_geometry import image_plane, ray_to_pixel, tube_mesh

# The 3-D view's world frame: the robot base turned upside down, so that the world z axis points
# up while the robot (base z) hangs down.
WORLD_T_BASE = make_transform(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 0.0])


class SceneView:
    def __init__(self, server, model, image_plane_distance_m: float):
        self.server = server
        self.model = model
        self.world_T_cam = WORLD_T_BASE @ model.base_T_cam
        self.plane_distance_m = image_plane_distance_m
        self._shown_poses: dict = {}   # what the scene shows of each world object
        scene = server.scene
        scene.set_up_direction("+z")
        intr = model.intrinsics
        cam_pose = self.world_T_cam
        fov = 2 * math.atan(intr.height / (2 * intr.fy))
        scene.add_camera_frustum("/camera", fov=fov, aspect=intr.width / intr.height, scale=0.06,
                                 thickness=0.002, color=(40, 40, 40),
                                 wxyz=matrix_to_wxyz(cam_pose[:3, :3]), position=cam_pose[:3, 3])
        plane_pose, w_m, h_m = image_plane(cam_pose, intr, image_plane_distance_m)
        blank = np.full((intr.height // 4, intr.width // 4, 3), 90, np.uint8)
        self.image = scene.add_image(
            "/camera_image", blank, w_m, h_m, format="jpeg", jpeg_quality=80,
            wxyz=matrix_to_wxyz(plane_pose[:3, :3]), position=plane_pose[:3, 3])
        bar = transform_points(WORLD_T_BASE, np.array([[-0.4, 0, -0.012], [0.4, 0, -0.012]]))
        scene.add_spline_catmull_rom("/mounting_bar", bar, thickness=0.012, color=(70, 70, 80))
        # A draggable 3-D goal, parked beside the robot and hidden until the operator asks for
        # it, so that its handles do not sit in the camera image.
        self.goal_gizmo = scene.add_transform_controls(
            "/goal_gizmo", scale=0.06, disable_rotations=True, visible=False,
            position=transform_points(WORLD_T_BASE, np.array([0.15, 0.0, 0.2])))
        # Initial view: through the camera, with its field of view. The image stands behind the
        # robot as a backdrop, so the 3-D tube and the ghost lie on the robot in the image;
        # orbit away to see the scene in 3-D.
        server.initial_camera.position = tuple(cam_pose[:3, 3])
        server.initial_camera.look_at = tuple(cam_pose[:3, 3] + cam_pose[:3, 2])
        server.initial_camera.up = tuple(-cam_pose[:3, 1])
        server.initial_camera.fov = fov
        self._preview_handles: list = []
        self._preview_lock = threading.Lock()   # previews come from viser's thread pool

    def pixel_of_click(self, event):
        """The camera-image pixel (u, v) under a click on the image, or None."""
        uv = ray_to_pixel(event.ray_origin, event.ray_direction, self.world_T_cam,
                          self.model.intrinsics, self.plane_distance_m)
        return None if uv is None else tuple(float(c) for c in uv)

    def gizmo_goal_camera_m(self) -> tuple:
        world = np.asarray(self.goal_gizmo.position, float)
        return tuple(transform_points(np.linalg.inv(self.world_T_cam), world))

    def set_gizmo_goal_camera_m(self, point_camera_m) -> None:
        """Put the gizmo at a goal point (3,) camera m (where a jog moved the goal)."""
        self.goal_gizmo.position = tuple(transform_points(self.world_T_cam,
                                                          np.asarray(point_camera_m, float)))

    def tube(self, name, bend, color, opacity=None):
        frames = WORLD_T_BASE @ frames_along_backbone(bend, 16)
        # Each frame at its section's radius (frame 0, the base, is section 1's).
        section = np.minimum(np.maximum(np.arange(len(frames)) - 1, 0) // 16,
                             self.model.sections - 1)
        verts, faces = tube_mesh(frames, self.model.body_radius_m[section], 18)
        return self.server.scene.add_mesh_simple(name, verts, faces, color=color,
                                                 opacity=opacity,
                                                 side="double" if opacity else "front")

    def show_estimate(self, bend) -> None:
        # Semi-transparent: seen through the camera it lies on the robot in the image, and the
        # markers must stay visible through it.
        self.tube("/estimated_shape", bend, (240, 200, 60), opacity=0.45)

    def show_preview(self, solution) -> None:
        with self._preview_lock:
            ghost = self.tube("/reference_ghost", solution.bend, (60, 200, 90), opacity=0.35)
            goal_world = transform_points(self.world_T_cam, solution.goal_camera_m)
            marker = self.server.scene.add_icosphere("/goal", radius=0.008,
                                                     color=(230, 40, 230), position=goal_world)
            self._preview_handles = [ghost, marker]

    def clear_preview(self) -> None:
        with self._preview_lock:
            handles, self._preview_handles = self._preview_handles, []
            for handle in handles:
                handle.remove()

    def show_objects(self, objects) -> None:
        """The task world (trimesh meshes) where the simulation has it now; only what moved is
        sent. Read without a lock: a pose a cycle old is fine for display."""
        if objects is None:
            return
        for cup in objects.cups:
            key = np.concatenate([cup.position_m, cup.up_m]).tobytes()
            if self._shown_poses.get(cup.name) == key:
                continue
            self._shown_poses[cup.name] = key
            mesh = cup.mesh()
            mesh.apply_transform(WORLD_T_BASE)
            self.server.scene.add_mesh_simple(
                f"/world/{cup.name}", mesh.vertices, mesh.faces,
                color=tuple(int(c) for c in cup.color_bgr[::-1]), side="double")
        for drawer in objects.drawers:
            if self._shown_poses.get(drawer.name) == drawer.opening_m:
                continue
            self._shown_poses[drawer.name] = drawer.opening_m
            for part, mesh in zip(("cabinet", "drawer"), drawer.meshes(), strict=True):
                mesh.apply_transform(WORLD_T_BASE)
                self.server.scene.add_mesh_simple(
                    f"/world/{drawer.name}/{part}", mesh.vertices, mesh.faces,
                    color=(70, 90, 120) if part == "cabinet" else (110, 140, 170))
