"""The operator app in the browser (viser): the live camera image with overlays, the 3-D scene
(estimated shape as a tube, the camera and its clickable image, the reference ghost, the goal),
goal setting by a click on the image or a 3-D gizmo, preview, Start and Stop, live status.

Threads: the control thread (app.control_thread) owns the loop and the simulated devices; viser
callbacks run in viser's thread pool and only solve previews (pure functions), update scene
handles (thread-safe) and queue commands; a UI thread streams the image and the status. Nothing
here blocks the control loop, and Stop goes through the same queue, where it always wins.
Where Linux permits, the control thread runs SCHED_FIFO (app.realtime_priority) and the app's
other threads SCHED_FIFO at priority 1, so that a browser on the same PC delays neither.
"""

from __future__ import annotations

import dataclasses
import math
import socket
import sys
import threading
import time
from collections import deque
from pathlib import Path

import numpy as np
import viser

from app.clock import WallClock
from app.config import Config, ConfigError
from app.control_loop import ControlLoop, LoopSettings, Mode
from app.control_thread import ControlThread
from app.devices import open_devices
from app.model import model_from_config
from app.overlay import draw_overlay
from app.realtime import GIL_SWITCH_INTERVAL_S, UI_THREAD_PRIORITY, threads_started_here_realtime
from app.recorder import RunRecorder
from app.task_panel import TaskPanel
from app.task_runner import build_world
from core.amorph import Goal, Solution, SolverOptions, solve
from core.camera_model import transform_points
from core.metrics import error_norms
from core.pcc import frames_along_backbone
from core.rotations import make_transform, matrix_to_wxyz
from core.view_geometry import image_plane, ray_to_pixel, tube_mesh
from drivers.sim_objects import ObjectWorld, WorldParams
from drivers.sim_render import RenderParams

# The 3-D view's world frame: the robot base turned upside down, so that the world z axis points
# up while the robot (base z) hangs down.
WORLD_T_BASE = make_transform(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 0.0])
PLANE_MODE, DEPTH_MODE = "robot plane (as in the paper)", "fixed depth Z"


def check_port_free(host: str, port: int) -> None:
    """viser silently moves to the next port when one is taken; refuse instead."""
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as exc:
            raise ConfigError(f"--port: {host}:{port} is not free ({exc.strerror})") from exc


@dataclasses.dataclass
class Preview:
    solution: Solution
    goal_pixel: tuple | None
    goal_camera_m: np.ndarray | None


def _fmt(value) -> str:
    return f"{value:.1f}" if isinstance(value, float) else str(value)


class OperatorApp:
    def __init__(self, cfg: Config, host: str = "127.0.0.1", port: int = 8080, task=None):
        """task: an app.task_file.Task whose world (objects on a table) and waypoints to load."""
        self.cfg = cfg
        # The UI's threads (streaming, viser's server) hand the GIL to the control thread within
        # a millisecond of its asking, not CPython's default 5 ms.
        sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
        self.model = model_from_config(cfg)
        self.clock = WallClock()
        self._task = task
        if port != 0:
            check_port_free(host, port)
        world = None
        if cfg.devices.simulated:
            world = (build_world(task) if task is not None else
                     ObjectWorld(WorldParams(table_z_m=RenderParams().table_height_below_base_m)))
        self.devices, self.model = open_devices(cfg, self.model, self.clock.now, objects=world)
        self.gripper = self.devices.gripper
        self._health: dict = {}
        self._health_at = -np.inf
        self.loop = ControlLoop(self.model, self.devices.camera, self.devices.actuator, self.clock,
                                LoopSettings.from_config(cfg))
        self.thread = ControlThread(self.loop, realtime_priority=cfg.app.realtime_priority)
        # The web server's threads and the streaming thread share the GIL with the control
        # thread, so they run real-time too, below it (see app.realtime).
        ui_priority = UI_THREAD_PRIORITY if cfg.app.realtime_priority else 0
        try:
            with threads_started_here_realtime(ui_priority):
                self.server = viser.ViserServer(host=host, port=port, label="shapeservo",
                                                verbose=False)
        except BaseException:
            self.devices.close()
            raise
        if port != 0 and self.server.get_port() != port:
            self.server.stop()
            self.devices.close()
            raise ConfigError(f"--port: {port} is not free")
        self.port = self.server.get_port()
        self.host = host
        self._lock = threading.Lock()
        self.preview: Preview | None = None
        self._preview_handles: list = []
        self._recorder: RunRecorder | None = None
        self._run_reference_tips: np.ndarray | None = None
        self._run_started_s: float | None = None
        self._trajectory: deque = deque(maxlen=600)
        self._errors: deque = deque(maxlen=600)
        self._last_record_time = None
        self.frames_streamed = 0
        self._shown_poses: dict = {}   # what the 3-D scene shows of each world object
        self.last_click_ms: float | None = None   # server-side time of the last click's preview
        self._halt = threading.Event()
        self.world_T_cam = WORLD_T_BASE @ self.model.base_T_cam
        self._build_scene()
        self._build_gui()
        self.thread.add_listener(self._on_cycle)
        self.thread.start()
        self._ui_thread = threading.Thread(target=self._ui_loop, name="ui-stream", daemon=True)
        with threads_started_here_realtime(ui_priority):
            self._ui_thread.start()

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    def close(self) -> None:
        if self._recorder is not None:
            self.toggle_recording()
        self._halt.set()
        self.thread.shutdown()
        self._ui_thread.join(2.0)
        self.devices.close()
        self.server.stop()

    # ------------------------------------------------------------------ scene

    def _build_scene(self) -> None:
        scene = self.server.scene
        scene.set_up_direction("+z")
        intr = self.model.intrinsics
        cam_pose = self.world_T_cam
        fov = 2 * math.atan(intr.height / (2 * intr.fy))
        scene.add_camera_frustum("/camera", fov=fov, aspect=intr.width / intr.height, scale=0.06,
                                 thickness=0.002, color=(40, 40, 40),
                                 wxyz=matrix_to_wxyz(cam_pose[:3, :3]), position=cam_pose[:3, 3])
        self._plane_d = self.cfg.app.image_plane_distance_m
        plane_pose, w_m, h_m = image_plane(cam_pose, intr, self._plane_d)
        blank = np.full((intr.height // 4, intr.width // 4, 3), 90, np.uint8)
        self.image_handle = scene.add_image(
            "/camera_image", blank, w_m, h_m, format="jpeg", jpeg_quality=80,
            wxyz=matrix_to_wxyz(plane_pose[:3, :3]), position=plane_pose[:3, 3])
        self.image_handle.on_click(self._on_image_click)
        bar = transform_points(WORLD_T_BASE, np.array([[-0.4, 0, -0.012], [0.4, 0, -0.012]]))
        scene.add_spline_catmull_rom("/mounting_bar", bar, thickness=0.012, color=(70, 70, 80))
        # A draggable 3-D goal, parked beside the robot and hidden until the operator asks for
        # it, so that its handles do not sit in the camera image.
        self.goal_gizmo = scene.add_transform_controls(
            "/goal_gizmo", scale=0.06, disable_rotations=True, visible=False,
            position=transform_points(WORLD_T_BASE, np.array([0.15, 0.0, 0.2])))
        self.goal_gizmo.on_update(self._on_gizmo)
        # Initial view: through the camera, with its field of view. The image stands behind the
        # robot as a backdrop, so the 3-D tube and the ghost lie on the robot in the image;
        # orbit away to see the scene in 3-D.
        self.server.initial_camera.position = tuple(cam_pose[:3, 3])
        self.server.initial_camera.look_at = tuple(cam_pose[:3, 3] + cam_pose[:3, 2])
        self.server.initial_camera.up = tuple(-cam_pose[:3, 1])
        self.server.initial_camera.fov = fov

    def _update_tube(self, name, bend, color, opacity=None):
        frames = WORLD_T_BASE @ frames_along_backbone(bend, 16)
        verts, faces = tube_mesh(frames, self.model.body_radius_m, 18)
        return self.server.scene.add_mesh_simple(name, verts, faces, color=color,
                                                 opacity=opacity,
                                                 side="double" if opacity else "front")

    def _update_objects(self) -> None:
        """The task world in the 3-D scene (trimesh meshes), where the simulation has it now.
        Read without a lock: a pose a cycle old is fine for display."""
        if not self.devices.simulated:
            return
        objects = self.devices.sim.world.objects
        for cup in objects.cups:
            key = np.concatenate([cup.position_m, cup.up_m]).tobytes()
            if self._shown_poses.get(cup.name) == key:
                continue   # unchanged since it was last sent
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

    # ------------------------------------------------------------------ GUI

    def _build_gui(self) -> None:
        gui = self.server.gui
        gui.configure_theme(control_width="large")
        self.status_md = gui.add_markdown("**mode:** starting")
        with gui.add_folder("Goal"):
            self.depth_mode = gui.add_dropdown("Goal depth", [PLANE_MODE, DEPTH_MODE],
                                               initial_value=PLANE_MODE)
            self.depth_z = gui.add_number("Depth Z (m)", 0.66, min=0.05, max=5.0, step=0.005)
            self.balance = gui.add_dropdown("Balance", ["curvature", "length", "none"],
                                            initial_value="curvature")
            self.use_tangent = gui.add_checkbox("Tangent constraint", False)
            self.tangent = gui.add_vector3("Tangent (camera frame)", (0.0, 1.0, 0.0), step=0.05)
            self.show_gizmo = gui.add_checkbox("Drag a 3-D goal", False,
                                               hint="Show a gizmo to drag the goal in 3-D")
            self.preview_md = gui.add_markdown("Click the camera image to set a goal.")
        with gui.add_folder("Control"):
            self.start_button = gui.add_button("Start", color="green")
            self.stop_button = gui.add_button("Stop", color="red")
            self.clear_button = gui.add_button("Clear goal")
        self.show_gizmo.on_update(lambda _e: setattr(self.goal_gizmo, "visible",
                                                      bool(self.show_gizmo.value)))
        self.start_button.on_click(lambda _e: self.start())
        self.stop_button.on_click(lambda _e: self.stop())
        self.clear_button.on_click(lambda _e: self.clear_goal())
        self.plot = gui.add_uplot(
            data=(np.zeros(1), np.zeros(1), np.zeros(1)),
            series=(viser.uplot.Series(label="time (s)"),
                    viser.uplot.Series(label="all sections (px)", stroke="black", width=2),
                    viser.uplot.Series(label="end effector (px)", stroke="purple", width=2)),
            title="image error", aspect=2.0,
            scales={"x": viser.uplot.Scale(time=False)})
        self.task_panel = TaskPanel(self, gui, self._task)
        with gui.add_folder("Recording", expand_by_default=False):
            self.record_folder = gui.add_text("Folder", "runs/recording")
            self.record_button = gui.add_button("Record")
            self.record_md = gui.add_markdown("Not recording.")
        self.record_button.on_click(lambda _e: self.toggle_recording())
        if self.devices.simulated:
            self._build_simulation_panel(gui)

    def _build_simulation_panel(self, gui) -> None:
        with gui.add_folder("Simulation", expand_by_default=False):
            self.reset_button = gui.add_button("Reset to retracted")
            self.mismatch = gui.add_slider("Tendon radius error", -0.3, 0.3, 0.01,
                                           self.cfg.sim.tendon_radius_error)
            self.lag = gui.add_slider("Actuator lag tau (s)", 0.0, 1.0, 0.05,
                                      self.cfg.sim.actuator_time_constant_s)
            self.image_noise = gui.add_slider("Image noise (grey levels)", 0.0, 10.0, 0.5,
                                              self.cfg.sim.image_noise_std)
            self.depth_noise = gui.add_slider("Depth noise (disparity px)", 0.0, 0.5, 0.01,
                                              self.cfg.sim.depth_subpixel_std)
        self.reset_button.on_click(lambda _e: self.reset_simulation())
        renderer = self.devices.sim.renderer
        self.image_noise.on_update(lambda _e: self.thread.call_in_loop(
            lambda: renderer.set_noise(image_noise_std=float(self.image_noise.value))))
        self.depth_noise.on_update(lambda _e: self.thread.call_in_loop(
            lambda: renderer.set_noise(depth_subpixel_std=float(self.depth_noise.value))))
        self.mismatch.on_update(lambda _e: self._set_sim(tendon_radius_error=self.mismatch.value))
        self.lag.on_update(lambda _e: self._set_sim(actuator_time_constant_s=self.lag.value))

    # ------------------------------------------------------------------ operator actions

    def _solver_options(self) -> SolverOptions:
        bend = self.loop.bend.copy()
        return SolverOptions(balance=self.balance.value, warm_start_bend=bend)

    def _tangent(self):
        if not self.use_tangent.value:
            return None
        return tuple(float(v) for v in self.tangent.value)

    def _on_image_click(self, event) -> None:
        t0 = time.perf_counter()
        try:
            self._handle_image_click(event)
        finally:
            self.last_click_ms = (time.perf_counter() - t0) * 1e3

    def _handle_image_click(self, event) -> None:
        uv = ray_to_pixel(event.ray_origin, event.ray_direction, self.world_T_cam,
                          self.model.intrinsics, self._plane_d)
        if uv is None:
            self.preview_md.content = "The click missed the camera image."
            return
        self.preview_pixel(tuple(float(c) for c in uv))

    def preview_pixel(self, uv) -> Preview:
        """Solve and show a preview for a goal pixel (the click handler's work)."""
        if self.depth_mode.value == PLANE_MODE:
            goal = Goal(pixel=uv, plane=True, tangent_camera=self._tangent())
        else:
            goal = Goal(pixel=uv, depth_m=float(self.depth_z.value),
                        tangent_camera=self._tangent())
        return self._show_preview(goal, uv)

    def _on_gizmo(self, _event) -> None:
        world = np.asarray(self.goal_gizmo.position, float)
        cam = transform_points(np.linalg.inv(self.world_T_cam), world)
        self._show_preview(Goal(point_camera_m=tuple(cam), tangent_camera=self._tangent()), None)

    def _show_preview(self, goal: Goal, uv) -> Preview:
        sol = solve(goal, self.model.geometry(), self._solver_options())
        preview = Preview(sol, uv, sol.goal_camera_m)
        if sol.reachable:
            with self._lock:
                self.preview = preview
            ghost = self._update_tube("/reference_ghost", sol.bend, (60, 200, 90), opacity=0.35)
            goal_world = transform_points(self.world_T_cam, sol.goal_camera_m)
            marker = self.server.scene.add_icosphere("/goal", radius=0.008, color=(230, 40, 230),
                                                     position=goal_world)
            with self._lock:
                self._preview_handles = [ghost, marker]
            warn = "".join(f"\n\n⚠ {w}" for w in sol.warnings)
            self.preview_md.content = (
                f"**Preview ready** (solved in {sol.solve_ms:.1f} ms, residual "
                f"{sol.residual_mm:.2f} mm). Press **Start** to servo to it.{warn}")
        else:
            # An unreachable or invalid goal shows its reason; the running reference is untouched.
            self.preview_md.content = f"**Goal refused:** {sol.reason}"
        return preview

    def start(self) -> None:
        with self._lock:
            preview = self.preview
        if preview is None:
            self.preview_md.content = "Set a goal first: click the camera image."
            return
        with self._lock:   # the UI thread iterates these
            self._trajectory.clear()
            self._errors.clear()
            self._run_started_s = None
        self._run_reference_tips = preview.solution.tips_camera_m
        self.thread.submit("set_reference", preview.solution.features)
        self.thread.submit("start")

    def stop(self) -> None:
        self.thread.submit("stop")
        self.task_panel.stop()

    def clear_goal(self) -> None:
        with self._lock:
            self.preview = None
        self.thread.submit("stop")
        self.thread.submit("set_reference", None)
        with self._lock:
            handles, self._preview_handles = self._preview_handles, []
        for handle in handles:
            handle.remove()
        self.preview_md.content = "Goal cleared. Click the camera image to set a goal."

    def toggle_recording(self) -> dict | None:
        """Start recording to the folder, or stop and write it; returns the metrics on stop."""
        with self._lock:
            recorder, self._recorder = self._recorder, None
        if recorder is None:
            folder = Path(self.record_folder.value.strip() or "runs/recording")
            if folder.exists() and any(folder.iterdir()):
                folder = folder.with_name(f"{folder.name}-{time.strftime('%Y%m%d-%H%M%S')}")
            with self._lock:
                self._recorder = RunRecorder(folder, self.cfg, self.cfg.app.stream_fps)
            self.record_button.label = "Stop recording"
            self.record_md.content = f"Recording to `{folder}` ..."
            return None
        metrics = recorder.close()
        self.record_button.label = "Record"
        if metrics is None:
            self.record_md.content = f"Saved `{recorder.folder}` (no servo run in it)."
        else:
            ss = metrics["steady_state"]
            self.record_md.content = (
                f"Saved `{recorder.folder}`: {metrics['cycles']} cycles, end effector "
                f"{ss['task_px']:.1f} px / {ss['task_mm']:.1f} mm at the end.")
        return metrics

    def _on_cycle(self, record) -> None:
        """Runs on the control thread after every cycle: keep it short."""
        self.task_panel.on_cycle(record)
        recorder = self._recorder
        if recorder is None:
            return
        truth = None
        tips = self._run_reference_tips
        if tips is not None and record.reference is not None and self.devices.simulated:
            # The simulated world knows the true shape; only the record's truth columns use it.
            true_tips = transform_points(self.model.cam_T_base,
                                         self.devices.sim.world.true_tip_poses()[:, :3, 3])
            truth = np.linalg.norm(true_tips - tips, axis=1) * 1e3
        recorder.add_cycle(record, truth)

    def reset_simulation(self) -> None:
        self.thread.submit("stop")
        self.thread.call_in_loop(self.devices.sim.world.reset)

    def _set_sim(self, **changes) -> None:
        """Change the simulated robot's parameters, on the control thread that owns it."""
        world = self.devices.sim.world

        def apply():
            world.params = dataclasses.replace(world.params, **changes)

        self.thread.call_in_loop(apply)

    # ------------------------------------------------------------------ streaming

    def _ui_loop(self) -> None:
        period = 1.0 / self.cfg.app.stream_fps
        next_t = time.monotonic()
        while not self._halt.is_set():
            next_t += period
            try:
                self._refresh()
            except Exception as exc:  # noqa: BLE001 - the stream must not die with one frame
                self.status_md.content = f"**display error:** {exc}"
            time.sleep(max(0.0, next_t - time.monotonic()))
            next_t = max(next_t, time.monotonic() - period)

    def _refresh(self) -> None:
        status = self.thread.latest()
        rec = status.record
        if rec is None:
            return
        new_cycle = rec.time_s != self._last_record_time
        self._last_record_time = rec.time_s
        with self._lock:
            preview = self.preview
            if new_cycle and rec.mode is Mode.RUNNING and np.all(rec.visible):
                if self._run_started_s is None:
                    self._run_started_s = rec.time_s
                self._trajectory.append(rec.features.copy())
                if rec.reference is not None:
                    n = error_norms(rec.features[None], rec.reference)
                    self._errors.append((rec.time_s - self._run_started_s,
                                         float(n["config_px"][0]), float(n["task_px"][0])))
            trajectory = list(self._trajectory)
            errors = np.array(self._errors)
        if rec.color_bgr is not None:
            img = draw_overlay(
                rec.color_bgr, self.model, corners=rec.marker_corners,
                estimated_bend=rec.estimated_bend,
                trajectories=trajectory if rec.mode is not Mode.IDLE else None,
                reference=rec.reference if rec.reference is not None else
                (preview.solution.features if preview else None),
                goal_pixel=preview.goal_pixel if preview else None,
                preview_bend=preview.solution.bend if preview else None,
                scale=self.cfg.app.stream_scale)
            self.image_handle.image = img[:, :, ::-1]
            self.frames_streamed += 1
            recorder = self._recorder
            if recorder is not None:
                recorder.add_frame(img)
        # Semi-transparent: seen through the camera it lies on the robot in the image, and the
        # markers must stay visible through it.
        self._update_tube("/estimated_shape", rec.estimated_bend, (240, 200, 60), opacity=0.45)
        self._update_objects()
        if len(errors):
            self.plot.data = (errors[:, 0], errors[:, 1], errors[:, 2])
        self.status_md.content = self._status_text(status, rec)
        self.task_panel.refresh()

    def _device_health(self) -> dict:
        """Device figures, read at most twice a second (the gripper's cost a bus transfer)."""
        now = time.monotonic()
        if now - self._health_at >= 0.5:
            self._health, self._health_at = self.devices.health(), now
        return self._health

    def _status_text(self, status, rec) -> str:
        n = self.model.sections
        age = None if rec.frame_age_s is None else rec.frame_age_s * 1e3
        lines = [f"**mode:** {rec.mode.value}",
                 f"control rate: {status.achieved_rate_hz:.1f} Hz "
                 f"(nominal {self.cfg.controller.rate_hz:g} Hz)",
                 f"frame age at the read: {'none' if age is None else f'{age:.0f} ms'}",
                 f"control thread: {self.thread.scheduling}",
                 f"markers seen: {int(np.sum(rec.visible))} / {n}"]
        if not self.devices.simulated:
            lines += [f"{key}: {_fmt(value)}" for key, value in self._device_health().items()]
        if rec.reference is not None and np.all(rec.visible):
            norms = error_norms(rec.features[None], rec.reference)
            duv = np.linalg.norm(rec.features[:, :2] - rec.reference[:, :2], axis=1)
            dz = np.abs(np.exp(rec.features[:, 2]) - np.exp(rec.reference[:, 2])) * 1e3
            lines.append(f"error, end effector: {norms['task_px'][0]:.1f} px / "
                         f"{norms['task_mm'][0]:.1f} mm")
            lines.append(f"error, all sections: {norms['config_px'][0]:.1f} px / "
                         f"{norms['config_mm'][0]:.1f} mm")
            settled = (np.all(duv < self.cfg.controller.settle_threshold_px)
                       and np.all(dz < self.cfg.controller.settle_threshold_mm))
            if settled and rec.mode in (Mode.RUNNING, Mode.HOLDING):
                lines.append("**✔ settled** (every section within "
                             f"{self.cfg.controller.settle_threshold_px:g} px and "
                             f"{self.cfg.controller.settle_threshold_mm:g} mm)")
        if rec.message:
            lines.append(f"**{rec.message}**" if rec.mode is Mode.FAULT else rec.message)
        if rec.mode is Mode.FAULT:
            lines.append("The robot holds. Press **Start** to resume.")
        return "  \n".join(lines)
