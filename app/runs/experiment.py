"""Headless servo experiments: `python -m app experiment SCENARIO.toml --out DIR`, on whatever
devices the file names.

In simulation the loop runs on a simulated clock through rendered images and real marker
detection; ground truth is read only to report the truth figures, never handed to the estimator
or the controller. On hardware (or a replay camera) it runs on the wall clock: the tendons first
move to the start lengths under the speed limit, then the loop servoes; the truth figures are
null. Ctrl-C holds the robot and writes what the run has.

Writes DIR/metrics.json, DIR/log.csv (one row per control cycle) and DIR/plot.png
(app.runs.results).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np

from app.config import Config, ConfigError
from app.config.reference_shape import goal_and_obstacles_base, reference_lengths, solve_reference
from app.config.robot_model import model_from_config
from app.control.clock import SimClock, WallClock
from app.control.cycle_log import CycleLog
from app.control.cycle_record import without_images
from app.control.loop import ControlLoop, CycleRecord, LoopSettings, Mode
from app.control.scheduling import Scheduling, control_thread, say_on_stderr
from app.control.start_pose import look_before_moving, move_to
from app.devices.factory import open_devices
from app.runs.results import ExperimentResult, summarize
from app.runs.run_mcap import TASK_EVENT, RunMcap
from app.runs.trajectory_follow import TrajectoryCommander
from core.backbone_error import mean_backbone_distance_m
from core.camera_model import transform_points
from core.pcc import backbone_points
from core.robot_model import RobotModel


def reference_features(cfg: Config, model: RobotModel, lengths=None) -> np.ndarray:
    """Reference features of the configured reference shape, checked to be visible."""
    lengths = reference_lengths(cfg, model) if lengths is None else lengths
    feats = model.features_of_lengths(lengths)
    points = model.feature_points_camera(lengths)
    for k, (f, p) in enumerate(zip(feats, points, strict=True)):
        if p[2] <= 0 or not model.intrinsics.contains(f[:2]):
            raise ConfigError(f"reference: the marker of section {k + 1} would be outside the "
                              f"camera image at ({f[0]:.0f}, {f[1]:.0f}) px")
    return feats


def start_lengths(cfg: Config, model: RobotModel, ref_lengths: np.ndarray) -> np.ndarray:
    """(N, T) m where the run starts: `[run] start`."""
    if cfg.run.start == "given":
        return np.array(cfg.run.start_tendon_lengths_m, float)
    if cfg.run.start == "reference":
        return np.array(ref_lengths, float)
    return model.retracted_lengths()


def run_experiment(cfg: Config, keep_images: bool = False,
                   log_path: Path | None = None,
                   ref_lengths: np.ndarray | None = None,
                   mcap_path: Path | None = None,
                   foxglove_port: int | None = None) -> ExperimentResult:
    """Run one servo experiment on the configured devices and compute its metrics. log_path:
    stream log.csv there as the cycles come (flushed every second). ref_lengths: the reference
    as app.config.reference_shape.reference_lengths gave it, when the caller checked it already.
    mcap_path, foxglove_port: run.mcap there; the same topics live on that port
    (app.runs.run_mcap)."""
    model = model_from_config(cfg)
    if ref_lengths is None:
        ref_lengths = reference_lengths(cfg, model)
    simulated = cfg.devices.simulated
    clock = SimClock() if simulated else WallClock()
    start = start_lengths(cfg, model, ref_lengths)
    devices, model = open_devices(cfg, model, clock.now,
                                  start_lengths_m=start if simulated else None,
                                  read_deadline=not simulated)
    with devices:
        ref_feats = reference_features(cfg, model, ref_lengths)
        ref_tips = model.tips_camera(ref_lengths)
        settings = LoopSettings.from_config(cfg)
        loop = ControlLoop(model, devices.camera, devices.actuator, clock, settings)
        scheduling = Scheduling.from_config(cfg)
        thread = control_thread(loop, scheduling, devices.world_step, say_on_stderr)
        if not simulated:
            look_before_moving(thread)
            move_to(devices.actuator, start, cfg.controller.max_tendon_speed_mps, clock,
                    settings.period_s, scheduling=scheduling)
        loop.submit("set_reference", ref_feats)
        loop.submit("start")
        # A trajectory: its goals follow one another after the first (app.runs.trajectory_follow)
        commander = None if cfg.reference.trajectory is None else TrajectoryCommander(
            cfg, model, loop.submit, solve_reference(cfg, model), wall_clock=not simulated)
        # The truth (for the log and the metrics only) wherever a simulated robot exists: fully
        # simulated, or the twin's.
        truth = devices.sim is not None
        log = None if log_path is None else CycleLog(
            log_path, model.sections, measured=devices.actuator.measured() is not None,
            truth=truth, tendons=model.tendons_per_section)
        recording = None if mcap_path is None and foxglove_port is None else RunMcap.for_loop(
            mcap_path, model, cfg.record, clock, live_port=foxglove_port, gripper=devices.gripper)
        shown = None               # the moving reference /robot/shape shows
        obstacles = ()
        if recording is not None:
            recording.event(clock.now(), TASK_EVENT + ("follow the goal's trajectory"
                                                       if commander is not None else
                                                       "reach the reference shape"))
            goal_base, obstacles = goal_and_obstacles_base(cfg, model)
            recording.set_scene(model.bend_from_lengths(ref_lengths),
                                goal_base, obstacles)

        cycles = int(round(cfg.run.duration_s * cfg.controller.rate_hz)) + 1
        records: list[CycleRecord] = []
        truth_err = []
        true_ends = []             # the true end effector a cycle (camera frame), for tracking
        # The true backbone a cycle, for the estimate's own error, reckoned after the run: not
        # on the control thread (0.5 ms a cycle), which on the twin keeps the wall clock.
        true_backbones = []
        last_image = None
        # After Ctrl-C the control thread may still finish a cycle (shutdown waits 2 s for it,
        # and a cycle can wait that long on a busy machine): the lists and the files are closed
        # under this lock, and a cycle after that is not taken.
        taking, ended = threading.Lock(), False

        def on_cycle(rec: CycleRecord) -> None:
            with taking:
                if not ended:
                    take(rec)

        def take(rec: CycleRecord) -> None:
            nonlocal last_image, shown
            true_backbone = None
            if truth:
                true_tips = transform_points(model.cam_T_base,
                                             devices.sim.plant.true_tip_poses()[:, :3, 3])
                # Against the reference in force: a trajectory's moves (its commander's).
                tips = ref_tips if commander is None else commander.reference_tips_camera()
                truth_err.append(np.linalg.norm(true_tips - tips, axis=1) * 1e3)
                true_ends.append(true_tips[-1])
                true_backbone = devices.sim.plant.backbone(0.005).points_m
                true_backbones.append(true_backbone)
            if log is not None:
                log.add(rec, rec.read_ms, truth_err[-1] if truth else None)
            if recording is not None:
                if commander is not None and commander.follower.last is not shown:
                    # The trajectory's reference as it moves, in /robot/shape.
                    shown = sol = commander.follower.last
                    recording.set_scene(sol.bend, transform_points(model.base_T_cam,
                                                                   sol.goal_camera_m),
                                        obstacles)
                recording.add(rec, true_backbone,
                              devices.sim.plant.motor_m.copy() if truth else None)
            if rec.color_bgr is not None:
                last_image = rec.color_bgr
            records.append(rec if keep_images else without_images(rec))

        thread.add_listener(on_cycle)
        if commander is not None:
            thread.add_listener(commander.on_cycle)    # after on_cycle: it moves the reference
        fault = None
        wall0 = time.perf_counter()
        try:
            thread.run(cycles, until=lambda rec: rec.mode is Mode.FAULT)
            if records and records[-1].mode is Mode.FAULT:
                if getattr(devices.camera, "ended", None) == "the recording ended":
                    records.pop()   # the replay is over: the run ends, not in a fault
                else:
                    fault = records[-1].message
        except KeyboardInterrupt:
            fault = "interrupted (Ctrl-C or SIGTERM): the robot holds"
        finally:
            with taking:
                ended = True
            if log is not None:
                log.close()
            if recording is not None:
                recording.close()      # finished and indexed, also after Ctrl-C
        wall = time.perf_counter() - wall0
        # What the devices counted (bus errors, replies missed, frames dropped), for the record.
        device_health = devices.health()
    if not records:
        raise ConfigError("the run recorded no cycle (the camera gave no frame)")
    n = len(records)
    if commander is not None:
        ref_feats = commander.follower.last.features     # the last point, held
    estimate_err = [1e3 * mean_backbone_distance_m(backbone_points(rec.estimated_bend, 16), true)
                    for rec, true in zip(records, true_backbones, strict=False)]
    result = summarize(records, ref_feats, truth_err_mm=np.array(truth_err[:n]) if truth_err
                       else None, wall_s=wall, last_image=last_image, fault=fault,
                       estimate_backbone_mm=np.array(estimate_err) if estimate_err
                       else None)
    result.metrics["devices"] = device_health
    if commander is not None:
        result.metrics["tracking"] = commander.tracking(
            records, model, np.array(true_ends[:n]) if true_ends else None)
    if thread.scheduling is not None and not simulated:
        result.metrics["control_thread"] = thread.scheduling     # what a hardware run got
    if recording is not None and (recording.dropped or recording.error):
        result.metrics["run_mcap"] = {"cycles_dropped": recording.dropped,
                                      "error": recording.error}
    return result


