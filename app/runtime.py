"""What the operator app does, without a UI: the devices, the one control loop on its thread, the
goal preview, the run's history for display, the recorder. The browser app (app.operator_app)
builds its panels over this; a test or another front end can drive it directly.

Threads: the control thread owns the loop and the devices; operator actions come from viser's
callback pool and reach the loop only through its queue (Stop wins) or call_in_loop; state shared
with them (the preview, the history, the recorder) changes under one lock. Previews solved
concurrently are kept in the order they were asked for: a slow, older solve never replaces a
newer preview.
"""

from __future__ import annotations

import dataclasses
import itertools
import threading
import time
from collections import deque
from pathlib import Path

import cv2
import numpy as np

from app.clock import WallClock
from app.config import Config, ConfigError
from app.control_loop import ControlLoop, CycleRecord, LoopSettings, Mode
from app.control_thread import ControlThread
from app.devices import open_devices
from app.model import model_from_config
from app.realtime import UI_THREAD_PRIORITY, threads_started_here_realtime
from app.recorder import RunRecorder
from app.task_world import build_world
from core.amorph import INTERACTIVE_BUDGET_MS, Goal, Solution, SolverOptions, solve
from core.camera_model import transform_points
from core.metrics import error_norms
from drivers.sim_objects import ObjectWorld, WorldParams
from drivers.sim_render import RenderParams

HEALTH_PERIOD_S = 0.5


@dataclasses.dataclass(frozen=True)
class Preview:
    solution: Solution
    goal_pixel: tuple | None
    goal_camera_m: np.ndarray | None
    sequence: int = 0


class OperatorRuntime:
    def __init__(self, cfg: Config, task=None):
        """task: an app.task_file.Task whose world (objects on a table) to simulate."""
        self.cfg = cfg
        self.task = task
        self.clock = WallClock()
        if cfg.app.realtime_priority:
            # OpenCV's worker pool runs at normal priority: a real-time thread that calls into it
            # (the camera's render, marker detection) would wait on threads a busy PC starves.
            # In the calling thread, OpenCV keeps the caller's priority.
            cv2.setNumThreads(1)
        world = None
        if cfg.devices.simulated:
            world = (build_world(task) if task is not None else
                     ObjectWorld(WorldParams(table_z_m=RenderParams().table_height_below_base_m)))
        # The drivers' own threads (a camera's capture thread, the SDK's) feed the control loop:
        # they start real-time, at the UI threads' priority, so that a busy PC does not starve
        # them (see app.realtime).
        with threads_started_here_realtime(UI_THREAD_PRIORITY if cfg.app.realtime_priority
                                           else 0):
            # On the wall clock a camera read keeps its deadline even if the driver's does not.
            self.devices, self.model = open_devices(cfg, model_from_config(cfg),
                                                    self.clock.now, objects=world,
                                                    read_deadline=True)
        self.gripper = self.devices.gripper
        self.loop = ControlLoop(self.model, self.devices.camera, self.devices.actuator,
                                self.clock, LoopSettings.from_config(cfg))
        self.thread = ControlThread(self.loop, realtime_priority=cfg.app.realtime_priority)
        self.thread.add_listener(self._on_cycle)
        self._lock = threading.Lock()
        self._preview: Preview | None = None
        self._asked = itertools.count(1)
        self._recorder: RunRecorder | None = None
        self._run_reference_tips: np.ndarray | None = None
        self._run_started_s: float | None = None
        self._trajectory: deque = deque(maxlen=600)
        self._errors: deque = deque(maxlen=600)
        self._last_record_time = None
        self._health: dict = {}
        self._health_at = -np.inf
        self._operator: int | None = None      # the client that operates (viser client id)

    @property
    def simulated(self) -> bool:
        return self.devices.simulated

    def start_thread(self) -> None:
        self.thread.start()

    def close(self) -> str | None:
        """Hold the robot, end the thread, write the recording, close the devices. Returns why
        the last hold failed, or None."""
        failed = self.thread.shutdown()
        if self.recording is not None:
            self.stop_recording()
        self.devices.close()
        return failed

    # ------------------------------------------------------------------ who operates

    @property
    def operator(self) -> int | None:
        with self._lock:
            return self._operator

    def may_operate(self, client_id: int | None) -> bool:
        """True for the operating client, and for calls that come from no client (this
        process's own code)."""
        with self._lock:
            return client_id is None or client_id == self._operator

    def take_control(self, client_id: int) -> str | None:
        """Make client_id the operator; why not, in words. Control passes only while the robot
        is not moving."""
        record = self.thread.latest().record
        moving = record is not None and record.mode is Mode.RUNNING
        with self._lock:
            if self._operator == client_id:
                return None
            if self._operator is not None and moving:
                return (f"client {self._operator} operates and the robot is moving: "
                        "control passes only while it stands")
            self._operator = client_id
        return None

    def client_gone(self, client_id: int) -> bool:
        """A client disconnected. If it operated, nobody does now and the robot holds at once
        (out of band). True if it was the operator."""
        with self._lock:
            if self._operator != client_id:
                return False
            self._operator = None
        self.thread.stop_now()
        return True

    # ------------------------------------------------------------------ goal and run

    @property
    def preview(self) -> Preview | None:
        with self._lock:
            return self._preview

    def solve_preview(self, goal: Goal, goal_pixel=None, balance: str = "curvature") -> Preview:
        """Solve a goal; a reachable one becomes the preview unless a newer one already did. A
        refused goal disarms the older preview: Start never servoes to a goal the operator
        clicked away from."""
        sequence = next(self._asked)
        options = SolverOptions(balance=balance, warm_start_bend=self.loop.bend.copy(),
                                time_budget_ms=INTERACTIVE_BUDGET_MS)
        sol = solve(goal, self.model, options)
        preview = Preview(sol, goal_pixel, sol.goal_camera_m, sequence)
        with self._lock:
            if self._preview is None or self._preview.sequence < sequence:
                self._preview = preview if sol.reachable else None
        return preview

    def start(self) -> str | None:
        """Servo to the preview; the reason in words when there is none."""
        with self._lock:
            preview = self._preview
            if preview is None:
                return "Set a goal first: click the camera image."
            self._trajectory.clear()
            self._errors.clear()
            self._run_started_s = None
            self._run_reference_tips = preview.solution.tips_camera_m
        self.thread.submit("set_reference", preview.solution.features)
        self.thread.submit("start")
        return None

    def stop(self) -> str | None:
        """Stop, out of band (app.control_thread.ControlThread.stop_now): why the immediate hold
        failed, or None."""
        return self.thread.stop_now()

    def clear_goal(self) -> None:
        with self._lock:
            self._preview = None
        self.thread.submit("stop")
        self.thread.submit("set_reference", None)

    def writable_path(self, path: str | Path) -> Path:
        """A path the browser asked to write, inside [app] files_folder (relative paths are
        taken inside it); ConfigError for one outside."""
        root = Path(self.cfg.app.files_folder).resolve()
        given = Path(str(path).strip())
        if not given.is_absolute() and given.parts[:1] == (Path(self.cfg.app.files_folder).name,):
            given = Path(*given.parts[1:]) if len(given.parts) > 1 else Path(".")
        target = (given if given.is_absolute() else root / given).resolve()
        if target != root and root not in target.parents:
            raise ConfigError(f"{path}: files are written only inside {root} "
                              "([app] files_folder)")
        return target

    # ------------------------------------------------------------------ recording

    @property
    def recording(self) -> Path | None:
        recorder = self._recorder
        return None if recorder is None else recorder.folder

    def start_recording(self, folder: str | Path) -> Path:
        """Record to folder (a new one beside it if it is not empty); returns where."""
        folder = self.writable_path(str(folder).strip() or "recording")
        if folder.exists() and any(folder.iterdir()):
            folder = folder.with_name(f"{folder.name}-{time.strftime('%Y%m%d-%H%M%S')}")
        recorder = RunRecorder(folder, self.cfg, self.cfg.app.stream_fps, self.model.sections,
                               measured=not self.simulated, truth=self.simulated)
        with self._lock:
            self._recorder = recorder
        return folder

    def stop_recording(self) -> tuple[Path | None, dict | None]:
        """Write the recording; (its folder, its metrics or None)."""
        with self._lock:
            recorder, self._recorder = self._recorder, None
        if recorder is None:
            return None, None
        return recorder.folder, recorder.close()

    def add_video_frame(self, image_bgr: np.ndarray) -> None:
        recorder = self._recorder
        if recorder is not None:
            recorder.add_frame(image_bgr)

    def _on_cycle(self, record: CycleRecord) -> None:
        """Runs on the control thread after every cycle: keep it short."""
        recorder = self._recorder
        if recorder is None:
            return
        truth = None
        tips = self._run_reference_tips
        if tips is not None and record.reference is not None and self.simulated:
            # The simulated world knows the true shape; only the record's truth columns use it.
            true_tips = transform_points(self.model.cam_T_base,
                                         self.devices.sim.world.true_tip_poses()[:, :3, 3])
            truth = np.linalg.norm(true_tips - tips, axis=1) * 1e3
        recorder.add_cycle(record, truth)

    # ------------------------------------------------------------------ for display

    def history(self, rec: CycleRecord) -> tuple[list, np.ndarray]:
        """The run's feature trajectories and error series (t, all px, end effector px), with
        rec added if it is a new running cycle with every marker seen."""
        with self._lock:
            if rec.time_s != self._last_record_time and rec.mode is Mode.RUNNING \
                    and np.all(rec.visible):
                if self._run_started_s is None:
                    self._run_started_s = rec.time_s
                self._trajectory.append(rec.features.copy())
                if rec.reference is not None:
                    n = error_norms(rec.features[None], rec.reference)
                    self._errors.append((rec.time_s - self._run_started_s,
                                         float(n["config_px"][0]), float(n["task_px"][0])))
            self._last_record_time = rec.time_s
            return list(self._trajectory), np.array(self._errors)

    def device_health(self) -> dict:
        """Device figures, read at most twice a second (a gripper's cost a bus transfer)."""
        now = time.monotonic()
        if now - self._health_at >= HEALTH_PERIOD_S:
            self._health, self._health_at = self.devices.health(), now
        return self._health

    def world_objects(self):
        """The simulated task world (for display), or None on hardware."""
        return self.devices.sim.world.objects if self.simulated else None

    # ------------------------------------------------------------------ simulation

    def reset_simulation(self) -> None:
        self.thread.submit("stop")
        self.thread.call_in_loop(self.devices.sim.world.reset)

    def set_simulation(self, **changes) -> None:
        """Change the simulated robot's parameters, on the control thread that owns it."""
        world = self.devices.sim.world

        def apply():
            world.params = dataclasses.replace(world.params, **changes)

        self.thread.call_in_loop(apply)

    def set_noise(self, **changes) -> None:
        renderer = self.devices.sim.renderer
        self.thread.call_in_loop(lambda: renderer.set_noise(**changes))
