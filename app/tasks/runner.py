"""Running a task in simulation: `python -m app task TASK.toml --trials N --out DIR`.

Each waypoint's goal goes through the reference-shape solver (warm-started from the current
estimate) and the one control loop servoes to it; app.tasks.sequencer switches to the next one
when every section is within the waypoint's thresholds (the paper's automatic switching) and
runs the gripper actions, exactly as in the app. A waypoint that times out ends the trial with
that reason. Success is judged by the world (cups inside cups, rice in the pot, the drawer's
opening), never by the sequence. The seeds vary the tendon-radius mismatch and the noise.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.config import ConfigError
from app.config.robot_model import model_from_config
from app.control.clock import SimClock, WallClock
from app.control.loop import ControlLoop, LoopSettings
from app.control.scheduling import Scheduling, control_thread, say_on_stderr
from app.devices.factory import open_devices
from app.runs.run_mcap import TASK_EVENT, RunMcap  # sideways: the runs' own record
from app.tasks.objects import build_task_objects, judge, measure
from app.tasks.sequencer import Step, TaskSequencer, TaskState
from app.tasks.task_file import Task, WaypointSpec, task_from_json, task_to_json
from core.amorph import Goal, SolverOptions, solve
from core.amorph.goal import resolve_goal
from core.camera_model import transform_points
from core.pcc import bend_from_arc
from core.robot_model import RobotModel


@dataclass
class TrialResult:
    seed: int
    success: bool
    reason: str | None
    duration_s: float
    waypoint_errors_px: list[float]
    world: dict = dataclasses.field(default_factory=dict)
    run_mcap_error: str | None = None      # the trial's run.mcap could not be written

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


def waypoint_goal(wp: WaypointSpec, model: RobotModel) -> Goal:
    """The solver's goal of a goal waypoint (one with no arcs and no tendon lengths)."""
    rot = model.cam_R_base
    tangent = (None if wp.tangent is None and wp.tangent_base is None else
               tuple(wp.tangent) if wp.tangent is not None else tuple(rot @ wp.tangent_base))
    if wp.goal_point_base_m is not None:
        point = tuple(transform_points(model.cam_T_base, np.array(wp.goal_point_base_m)))
        return Goal(point_camera_m=point, tangent_camera=tangent,
                    tangent_weight=wp.tangent_weight)
    if wp.goal_point_m is not None:
        return Goal(point_camera_m=tuple(wp.goal_point_m), tangent_camera=tangent,
                    tangent_weight=wp.tangent_weight)
    return Goal(pixel=tuple(wp.goal_pixel), depth_m=wp.goal_depth_m, plane=wp.plane,
                tangent_camera=tangent, tangent_weight=wp.tangent_weight)


def waypoint_reference(wp: WaypointSpec, model: RobotModel, warm_bend) -> np.ndarray:
    """Reference features for a waypoint; ConfigError with the reason if it cannot be reached."""
    if wp.arcs is not None or wp.tendon_lengths_m is not None:
        return model.features_of_lengths(waypoint_lengths(wp, model))
    sol = solve(waypoint_goal(wp, model), model,
                SolverOptions(balance=wp.balance, warm_start_bend=warm_bend))
    if not sol.reachable:
        raise ConfigError(f"waypoint {wp.name!r}: {sol.reason}")
    return sol.features


def waypoint_scene(wp: WaypointSpec, model: RobotModel) -> tuple:
    """What run.mcap's /robot/shape shows for a waypoint (RunMcap.set_scene): the shape (bend
    (N, 3)) of one given as arcs or tendon lengths, or the goal (3,) m in the base frame of a
    goal waypoint (whose solved shape the sequencer does not keep)."""
    if wp.arcs is not None or wp.tendon_lengths_m is not None:
        return model.bend_from_lengths(waypoint_lengths(wp, model)), None
    try:
        goal_camera = resolve_goal(waypoint_goal(wp, model), model)
    except ValueError:
        return None, None          # a pixel whose ray misses the plane: nothing to draw
    return None, transform_points(model.base_T_cam, goal_camera)


def waypoint_lengths(wp: WaypointSpec, model: RobotModel) -> np.ndarray:
    """Tendon lengths (N, T) of a waypoint given as arcs or tendon lengths."""
    if wp.arcs is not None:
        a = np.array([[x.length_m, x.curvature_per_m, np.deg2rad(x.direction_deg)]
                      for x in wp.arcs])
        return model.lengths_from_bend(bend_from_arc(*a.T))
    return np.array(wp.tendon_lengths_m, float)


def task_steps(task: Task, references: list[np.ndarray] | None = None) -> list[Step]:
    """The sequencer's steps for a task's waypoints, with their references as check_waypoints
    gave them (None: resolved when each starts)."""
    refs = references if references is not None else [None] * len(task.spec.waypoint)
    return [Step(wp.name, None if ref is None else np.array(ref), wp.threshold_px,
                 wp.threshold_mm, wp.timeout_s, wp.action, wp.wait_s, payload=wp)
            for wp, ref in zip(task.spec.waypoint, refs, strict=True)]


def run_trial(task: Task, seed: int, references: list[np.ndarray] | None = None,
              mcap_path: Path | None = None) -> TrialResult:
    """One trial on the task's devices. Wherever the world is simulated (fully, or on the
    digital twin) the seed varies the tendon-radius mismatch and the noise, and the world judges
    success; on hardware the trial succeeds when the sequence finishes. The trial runs on the
    simulated clock only when every device is simulated. references: check_waypoints' answers
    (None: solved here); mcap_path: where to write the trial's run.mcap (app.runs.run_mcap)."""
    base = task.config
    simulated = base.devices.simulated
    cfg = base
    if base.devices.sim_world:
        rng = np.random.default_rng(seed)
        sim = dataclasses.replace(base.sim, seed=seed,
                                  tendon_radius_error=base.sim.tendon_radius_error
                                  * float(rng.uniform(0.5, 1.5)))
        cfg = dataclasses.replace(base, sim=sim)
    model = model_from_config(cfg)
    clock = SimClock() if simulated else WallClock()
    world = build_task_objects(task) if cfg.devices.sim_world else None
    devices, model = open_devices(cfg, model, clock.now, objects=world,
                                  read_deadline=not simulated)
    with devices:
        if references is None:
            try:
                references = check_waypoints(task, model)
            except ConfigError as exc:
                return TrialResult(seed, False, str(exc), 0.0, [], {})
        loop = ControlLoop(model, devices.camera, devices.actuator, clock,
                           LoopSettings.from_config(cfg))
        sequencer = TaskSequencer(
            task_steps(task, references), loop, devices.gripper,
            resolve=lambda step, bend: waypoint_reference(step.payload, model, bend))
        thread = control_thread(loop, Scheduling.from_config(cfg), devices.world_step,
                                say_on_stderr)
        recording = (None if mcap_path is None
                     else RunMcap.for_loop(mcap_path, model, cfg.record, clock,
                                           gripper=devices.gripper))
        if recording is not None:
            recording.event(clock.now(), f"{TASK_EVENT}{task.spec.name}")
            thread.add_listener(recording.add)
        t0 = clock.now()
        try:
            # A first look, so that the first reference is warm-started from the image.
            thread.run(cycles=1)
            sequencer.run()
            thread.add_listener(lambda rec: sequencer.on_cycle(rec, clock.now(), loop.bend))
            if recording is not None:
                thread.add_listener(task_events(
                    sequencer, recording, lambda step: waypoint_scene(step.payload, model)))
            if sequencer.state is TaskState.RUNNING:
                thread.run(until=lambda _rec: sequencer.state is not TaskState.RUNNING)
        except KeyboardInterrupt:
            sequencer.abort()
            sequencer.message = "interrupted by the operator (Ctrl-C): the robot holds"
        finally:
            if recording is not None:
                recording.close()      # finished and indexed, also after Ctrl-C
        duration = clock.now() - t0
    mcap_error = None if recording is None else recording.error
    errors = list(sequencer.errors_px)
    measured = measure(task, world) if world is not None else {}
    if sequencer.state is not TaskState.DONE:
        return TrialResult(seed, False, sequencer.message, duration, errors, measured,
                           mcap_error)
    if world is None:
        return TrialResult(seed, True, None, duration, errors, measured, mcap_error)
    success, reason = judge(task, world)
    return TrialResult(seed, success, reason, duration, errors, measured, mcap_error)


def task_events(sequencer: TaskSequencer, recording, scene_of=None):
    """A listener that puts the sequence's own account into run.mcap's /events (a RunMcap's
    event()): each waypoint as it begins, and the sequencer's messages (a gripper action, a
    timeout, why it paused, that it finished). scene_of(step) -> (bend or None, goal or None):
    each waypoint's shape or goal, which goes to /robot/shape as it begins
    (recording.set_scene)."""
    said: dict = {"index": None, "message": None}

    def listen(rec) -> None:
        i = sequencer.index
        if i != said["index"] and i < len(sequencer.steps) and \
                sequencer.state is TaskState.RUNNING:
            said["index"] = i
            if scene_of is not None:
                recording.set_scene(*scene_of(sequencer.steps[i]))
            recording.event(rec.time_s, f"task: waypoint {i + 1} of {len(sequencer.steps)}, "
                                        f"{sequencer.steps[i].name!r}")
        if sequencer.message and sequencer.message != said["message"]:
            said["message"] = sequencer.message
            recording.event(rec.time_s, f"task: {sequencer.message}",
                            sequencer.state is TaskState.FAILED)
    return listen


def check_waypoints(task: Task, model: RobotModel | None = None) -> list[np.ndarray]:
    """Every waypoint's reference features (N, 3), resolved before anything moves: a goal the
    solver cannot reach, a shape outside the length stops or a marker outside the image is a
    ConfigError naming the waypoint. Goals are solved here, from the straight robot, once: the
    sequencer servoes to these answers, so that nothing is solved on the control thread."""
    model = model_from_config(task.config) if model is None else model
    bend = model.retracted_bend()
    low, high = model.stops_m()
    references = []
    for wp in task.spec.waypoint:
        if wp.arcs is not None or wp.tendon_lengths_m is not None:
            lengths = waypoint_lengths(wp, model)
            if lengths.shape != model.lengths_shape:
                raise ConfigError(f"waypoint {wp.name!r}: tendon lengths need one row of "
                                  f"{model.tendons_per_section} a section ({model.sections})")
            if np.any(lengths < low - 1e-9) or np.any(lengths > high + 1e-9):
                i, j = np.argwhere((lengths < low - 1e-9) | (lengths > high + 1e-9))[0]
                raise ConfigError(f"waypoint {wp.name!r}: a tendon length is outside the stops "
                                  f"(section {i + 1} tendon {j + 1}: {lengths[i, j]:.4f} m, "
                                  f"stops [{low[i, j]:g}, {high[i, j]:g}] m)")
            problems = model.shape_problems(lengths)
            if problems:
                raise ConfigError(f"waypoint {wp.name!r}: " + "; ".join(problems))
        references.append(waypoint_reference(wp, model, bend))  # ConfigError: the reason
    return references


def trial_run(params: dict, folder: Path) -> dict:
    """One trial of a sweep (app.runs.sweep's run_one): params task (task_to_json), seed,
    references (lists), record; its TrialResult as JSON."""
    task = task_from_json(params["task"])
    references = [np.array(r, float) for r in params["references"]]
    mcap_path = folder / "run.mcap" if params["record"] else None
    return run_trial(task, params["seed"], references, mcap_path).to_json()


def run_task(task: Task, trials: int, out_dir: Path, first_seed: int = 0,
             progress=None, record: bool = False, options=None) -> dict:
    """record: each trial's run.mcap in out_dir/trial_<seed>/. Trials in simulation go
    through the sweep runner (app.runs.sweep; options: its SweepOptions), each in
    out_dir/trial_<seed>/; trials on devices (the twin's, a lab's) run here, one after the
    other, so that the robot is this process's and its Ctrl-C holds it."""
    from app.runs.sweep import RunSpec, SweepOptions, run_sweep  # sideways: the runs' runner

    references = check_waypoints(task)
    wall0 = time.perf_counter()
    seeds = [first_seed + i for i in range(trials)]
    failed, interrupted = [], False
    if task.config.devices.simulated:
        as_json = task_to_json(task)
        refs = [np.asarray(r).tolist() for r in references]
        specs = [RunSpec({"task": as_json, "seed": seed, "references": refs, "record": record},
                         f"trial_{seed}", f"seed {seed}") for seed in seeds]
        sweep = run_sweep(specs, trial_run, out_dir, options or SweepOptions(), title="task")
        interrupted = sweep.interrupted
        results = [TrialResult(**o.result) for o in sweep.outcomes if o.ok]
        failed = [{"seed": o.spec.params["seed"], "error": o.error} for o in sweep.failed]
        for r in results if progress is not None else ():
            progress(r)
    else:
        results = []
        for seed in seeds:
            folder = out_dir / f"trial_{seed}"
            folder.mkdir(parents=True, exist_ok=True)
            results.append(run_trial(task, seed, references,
                                     folder / "run.mcap" if record else None))
            if progress is not None:
                progress(results[-1])
    successes = sum(r.success for r in results)
    summary = {
        "task": task.spec.name, "trials": trials, "successes": successes,
        "success_rate": successes / trials if trials else 0.0,
        "mean_trial_s": float(np.mean([r.duration_s for r in results])) if results else 0.0,
        "wall_seconds": time.perf_counter() - wall0,
        "trials_detail": [r.to_json() for r in results],
        "failed": failed,
        "interrupted": interrupted,     # Ctrl-C: the trials that finished, the rest not run
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "results.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary
