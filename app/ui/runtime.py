"""What the operator app does, without a UI: the devices, the one control loop on its thread, and
the jobs around it, each in its own module (app.ui.operator_lease: who operates;
app.ui.previews: goal previews; app.ui.run_recording: recording; app.ui.display_history: the
run's history for display; app.ui.simulation_controls; app.ui.files_folder: where the browser
may write). The browser app (app.ui.operator_app) builds its panels over this; a test or another
front end can drive it directly.

Threads: the control thread owns the loop and the devices; operator actions come from viser's
callback pool and reach the loop only through its queue (Stop wins) or call_in_loop; the state
each job shares with them changes under that job's own lock.
"""

from __future__ import annotations

import time
from pathlib import Path

import cv2
import numpy as np

from app.config import Config, ConfigError
from app.config.robot_model import model_from_config
from app.control.clock import WallClock
from app.control.loop import ControlLoop, CycleRecord, LoopSettings, Mode
from app.control.realtime import UI_THREAD_PRIORITY, threads_started_here_realtime
from app.control.scheduling import Scheduling, control_thread
from app.devices.factory import open_devices
from app.tasks.objects import build_task_objects
from app.ui.display_history import DisplayHistory
from app.ui.files_folder import writable_path
from app.ui.follow_mode import FollowMode, GoalOutcome
from app.ui.operator_lease import OperatorLease
from app.ui.previews import Preview, Previews
from app.ui.run_recording import RunRecording
from app.ui.simulation_controls import SimulationControls
from app.ui.web_access import AccessPolicy
from core.amorph import INTERACTIVE_BUDGET_MS, Goal, SolverOptions
from core.camera_model import transform_points
from drivers.sim.objects import TaskObjects, WorldParams
from drivers.sim.render import RenderParams

__all__ = ["HEALTH_PERIOD_S", "OperatorRuntime", "Preview"]
HEALTH_PERIOD_S = 0.5


class OperatorRuntime:
    def __init__(self, cfg: Config, task=None):
        """task: an app.tasks.task_file.Task whose world (objects on a table) to simulate."""
        self.cfg = cfg
        self.task = task
        self.clock = WallClock()
        if cfg.app.realtime_priority:
            # OpenCV's worker pool runs at normal priority: a real-time thread that calls into it
            # (the camera's render, marker detection) would wait on threads a busy PC starves.
            # In the calling thread, OpenCV keeps the caller's priority.
            cv2.setNumThreads(1)
        world = None
        if cfg.devices.sim_world:
            world = (build_task_objects(task) if task is not None else
                     TaskObjects(WorldParams(table_z_m=RenderParams().table_height_below_base_m)))
        # The drivers' own threads (a camera's capture thread, the SDK's) feed the control loop:
        # they start real-time, at the UI threads' priority, so that a busy PC does not starve
        # them (see app.control.realtime).
        with threads_started_here_realtime(UI_THREAD_PRIORITY if cfg.app.realtime_priority
                                           else 0):
            # On the wall clock a camera read keeps its deadline even if the driver's does not.
            self.devices, self.model = open_devices(cfg, model_from_config(cfg),
                                                    self.clock.now, objects=world,
                                                    read_deadline=True)
        self.gripper = self.devices.gripper
        self.loop = ControlLoop(self.model, self.devices.camera, self.devices.actuator,
                                self.clock, LoopSettings.from_config(cfg))
        # The status panel shows what the thread got (thread.scheduling), refused or not.
        self.thread = control_thread(self.loop, Scheduling.from_config(cfg),
                                     self.devices.world_step)
        self.thread.add_listener(self._on_cycle)
        self.lease = OperatorLease()
        self.previews = Previews(self.model)
        self.follow = FollowMode(self.model, self.thread, self.previews)
        self.recorder = RunRecording(cfg, self.model, self.devices.sim, self.clock,
                                     gripper=self.gripper)
        self.display = DisplayHistory()
        # The twin's plant follows its bench's servos: its robot and motors are not the
        # simulation's to change.
        self.simulation = (SimulationControls(self.devices.sim, self.thread)
                           if self.simulated else None)
        self._health: dict = {}
        self._health_at = -np.inf
        self._start_asked_at: int | None = None
        self.live = None                 # app.runs.run_mcap.RunMcap serving --foxglove-port
        self._told_problem: str | None = None
        self.live_relay = None           # app.ui.foxglove_relay.FoxgloveRelay beyond loopback

    @property
    def simulated(self) -> bool:
        """Every device simulated (on the twin the actuator is the real driver)."""
        return self.devices.simulated and self.devices.twin is None

    def start_thread(self) -> None:
        self.thread.start()

    def close(self) -> str | None:
        """Hold the robot, end the thread, write the recording, close the devices. Returns why
        the last hold failed, or None."""
        failed = self.thread.shutdown()
        if self.recording is not None:
            self.stop_recording()
        if self.live_relay is not None:
            self.live_relay.close()
        if self.live is not None:
            self.live.close()
        self.devices.close()
        return failed

    def start_live_view(self, port: int, policy: AccessPolicy | None = None) -> str:
        """The run's topics live to Foxglove (app.runs.run_mcap, no file); returns the URL to
        connect to. On loopback (policy None or a loopback one) foxglove-sdk's server listens
        on 127.0.0.1:port; beyond it the server stays on loopback and app.ui.foxglove_relay
        serves policy's host and port behind the app's token."""
        from app.runs.run_mcap import RunMcap

        beyond = policy is not None and not policy.loopback
        self.live = RunMcap.for_loop(None, self.model, self.cfg.record, self.clock,
                                     live_port=0 if beyond else port)
        if not beyond:
            return f"ws://127.0.0.1:{port}"
        from app.ui.foxglove_relay import FoxgloveRelay

        try:
            self.live_relay = FoxgloveRelay(policy.host, port, self.live.live_port, policy)
        except OSError as exc:
            raise ConfigError(f"--foxglove-port: {port}: {exc.strerror or exc}") from exc
        host = f"[{policy.host}]" if ":" in policy.host else policy.host
        return f"ws://{host}:{port}/?token={policy.token}"

    # ------------------------------------------------------------------ who operates

    @property
    def operator(self) -> int | None:
        return self.lease.operator

    def may_operate(self, client_id: int | None) -> bool:
        return self.lease.may_operate(client_id)

    def take_control(self, client_id: int) -> str | None:
        """Make client_id the operator; why not, in words. Control passes only while the robot
        is not moving."""
        record = self.thread.latest().record
        moving = self.start_pending() or record is not None and record.mode is Mode.RUNNING
        refused = self.lease.take(client_id, moving)
        if refused is None:
            self.recorder.event(f"client {client_id} took control")
        return refused

    def start_pending(self) -> bool:
        """A Start still in the loop's queue: a robot about to move."""
        return self._start_asked_at is not None and \
            self.thread.latest().cycles <= self._start_asked_at

    def note(self, action: str) -> None:
        """Who pressed what, into a recording's run.mcap (/events)."""
        who = "the app" if self.operator is None else f"client {self.operator}"
        self.recorder.event(f"{who}: {action}")
        if self.live is not None:
            self.live.event(self.clock.now(), f"{who}: {action}")

    def client_gone(self, client_id: int) -> bool:
        """A client disconnected. If it operated, nobody does now and the robot holds at once
        (out of band). True if it was the operator."""
        if not self.lease.release(client_id):
            return False
        self.thread.stop_now()
        self.recorder.event(f"client {client_id}, the operator, disconnected: the robot holds")
        return True

    # ------------------------------------------------------------------ goal and run

    @property
    def preview(self) -> Preview | None:
        return self.previews.current

    def solve_preview(self, goal: Goal, goal_pixel=None, balance: str = "curvature") -> Preview:
        """Solve a goal from the current estimate (app.ui.previews)."""
        return self.previews.solve(goal, self.loop.bend.copy(), goal_pixel, balance)

    def set_goal(self, goal: Goal, goal_pixel=None, balance: str = "curvature") -> GoalOutcome:
        """An operator's goal: with Follow on and the robot running, its reference at once
        (app.ui.follow_mode); otherwise a preview for Start."""
        if self.follow.live(self.start_pending()):
            options = SolverOptions(balance=balance, time_budget_ms=INTERACTIVE_BUDGET_MS)
            outcome = self.follow.follow(goal, options, goal_pixel)
            sol = outcome.preview.solution
            if sol is not None and sol.reachable:      # what recordings draw, as it moves
                self._show_solution_in_records(sol)
            return outcome
        return GoalOutcome(self.solve_preview(goal, goal_pixel, balance), False)

    def start(self) -> str | None:
        """Servo to the preview; the reason in words when there is none."""
        preview = self.previews.current
        if preview is None:
            return "Set a goal first: click the camera image."
        self.display.clear()
        sol = preview.solution
        self.recorder.set_reference(sol.tips_camera_m)
        self._show_solution_in_records(sol)
        # Cycles finished when the Start was asked: the next one applies it.
        self._start_asked_at = self.thread.latest().cycles
        self.thread.submit("set_reference", preview.solution.features)
        self.thread.submit("start")
        self.follow.started(preview)
        self.note("Start")
        return None

    def _show_solution_in_records(self, sol) -> None:
        goal_base = (None if sol.goal_camera_m is None else
                     transform_points(self.model.base_T_cam, sol.goal_camera_m))
        self.show_in_records(sol.bend, goal_base)

    def show_in_records(self, reference_bend, goal_base_m) -> None:
        """The reference shape and goal that run.mcap's /robot/shape draws from now on, in the
        recording and the live view (a task's waypoint, as it begins)."""
        self.recorder.set_scene(reference_bend, goal_base_m)
        if self.live is not None:
            self.live.set_scene(reference_bend, goal_base_m)

    def stop(self) -> str | None:
        """Stop, out of band (app.control.thread.ControlThread.stop_now): why the immediate hold
        failed, or None."""
        failed = self.thread.stop_now()
        self.note("Stop" + ("" if failed is None else f" (the hold failed: {failed})"))
        return failed

    def recording_problem(self) -> str | None:
        """A run.mcap that cannot be written: the recording's, else the live view's. Said once
        in the live view's /events (as an error) when it first appears."""
        live = self.live
        problem = self.recorder.mcap_error or (None if live is None else live.error)
        if problem is not None and problem != self._told_problem and live is not None:
            live.event(self.clock.now(), f"recording: {problem}", error=True)
        self._told_problem = problem
        return problem

    def recover(self) -> None:
        """The operator's Recover: the loop brings back servos whose hardware error latched,
        between cycles, only while the robot holds or has faulted (app.control.loop); its
        message says what it did."""
        self.note("Recover")
        self.thread.submit("recover")

    def clear_goal(self) -> None:
        self.note("Clear goal")
        self.previews.clear()
        self.thread.submit("stop")
        self.thread.submit("set_reference", None)

    def writable_path(self, path: str | Path) -> Path:
        """A path the browser asked to write (app.ui.files_folder)."""
        return writable_path(self.cfg.app.files_folder, path)

    # ------------------------------------------------------------------ recording

    @property
    def recording(self) -> Path | None:
        return self.recorder.folder

    def start_recording(self, folder: str | Path) -> Path:
        """Record to folder inside the files folder (a new one beside it if it is not empty);
        returns where."""
        return self.recorder.start(self.writable_path(str(folder).strip() or "recording"))

    def stop_recording(self) -> tuple[Path | None, dict | None]:
        """Write the recording; (its folder, its metrics or None). What the operator did just
        before (an Abort queued for the loop, and the task's account of it) goes in first: the
        loop runs its queue, for at most a second (a stuck loop does not keep the recording
        from being written)."""
        self.thread.flush_calls(timeout_s=1.0)
        return self.recorder.stop()

    def add_video_frame(self, image_bgr: np.ndarray) -> None:
        self.recorder.add_frame(image_bgr)

    def _on_cycle(self, record: CycleRecord) -> None:
        """Runs on the control thread after every cycle: keep it short."""
        self.recorder.on_cycle(record)
        if self.live is not None:
            self.live.add(record, None if self.devices.sim is None
                          else self.devices.sim.plant.backbone(0.01).points_m)

    # ------------------------------------------------------------------ for display

    def history(self, rec: CycleRecord) -> tuple[list, np.ndarray]:
        """The run's feature trajectories and error series (app.ui.display_history)."""
        return self.display.add(rec)

    def device_health(self) -> dict:
        """Device figures, at most twice a second. A gripper's are read from the bus on the
        control thread, between cycles (its refresh()), never from the UI's."""
        now = time.monotonic()
        if now - self._health_at >= HEALTH_PERIOD_S:
            refresh = getattr(self.gripper, "refresh", None)
            if refresh is not None:
                self.thread.call_in_loop(refresh)
            self._health, self._health_at = self.devices.health(), now
        return self._health

    def world_objects(self):
        """The simulated task's objects (for display), or None on hardware."""
        return self.devices.sim.plant.objects if self.devices.sim is not None else None

    # ------------------------------------------------------------------ simulation

    def reset_simulation(self) -> None:
        self.simulation.reset()

    def set_simulation(self, **changes) -> None:
        """Change the simulated robot's parameters, on the control thread that owns it."""
        self.simulation.set_robot(**changes)

    def set_noise(self, **changes) -> None:
        self.simulation.set_noise(**changes)
