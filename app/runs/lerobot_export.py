"""Recorded runs as a LeRobot dataset (`python -m app export lerobot RUN_DIR... --out DIR`): each
run's run.mcap is an episode, a frame a control cycle as /servo has them.

  observation.images.color   the cycle's camera frame (/camera/color; a cycle without one
                             repeats the last, and the export says how many)
  observation.state          the measured tendon lengths (m; where the actuator measures none,
                             the accepted setpoints), then each section's estimated arc
                             (length m, curvature 1/m, bending direction rad), then the gripper
                             (1 closed, 0 open) where an episode has one
  action                     the commanded tendon lengths (m), then the gripper command: the
                             state the gripper is in at the next cycle (the last one holds)
  task                       the run's `episode task: ...` event in /events
                             (app.runs.run_mcap.TASK_EVENT), or --task

A dataset has one fps and one robot: runs at other rates or of other shapes are refused by
name. The format and its writer: app.runs.lerobot_dataset.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from app.config import ConfigError
from app.runs.lerobot_dataset import DatasetWriter, Episode
from app.runs.recorded_run import RecordedRun, run_mcap_of
from app.runs.run_mcap import TASK_EVENT

DEFAULT_TASK = "reach the reference shape"


@dataclass
class RunEpisode:
    """One run, read for export. state (K, S), action (K, A) as _names has them; jpegs: K JPEG
    frames; fps: the run's control rate (integer Hz); gripper: whether the run had one."""
    path: Path
    sections: int
    tendons: int
    state: np.ndarray
    action: np.ndarray
    jpegs: list[bytes]
    repeated_frames: int
    fps: int
    task: str
    gripper: bool
    image_hw: tuple[int, int]


def read_run(folder: Path, task: str | None = None) -> RunEpisode:
    """The run in folder as an episode. ConfigError when it cannot be one."""
    path = run_mcap_of(folder)
    with RecordedRun(path) as run:
        servo, times_ns = run.servo, run.log_times_ns
        frames = dict(run.color_frames())
        events = run.events
    first = servo[0]
    if first.get("estimated_arcs") is None:
        raise ConfigError(f"{path}: recorded before /servo had the estimated arcs (record the "
                          "run again)")
    tendons = np.asarray(first["setpoint_m"], float).shape           # (N, T)
    n, t = tendons
    fps = _fps(path, np.diff(times_ns) / 1e9)
    gripper = any(m.get("gripper_closed") is not None for m in servo)
    if not frames:
        raise ConfigError(f"{path}: no camera frame in /camera/color")
    # A cycle without a frame repeats the last one (those before the first, the first).
    last, repeated = next(iter(frames.values())), 0
    state, action, jpegs = [], [], []
    for k, msg in enumerate(servo):
        setpoint = np.asarray(msg["setpoint_m"], float)
        measured = msg.get("measured_m")
        measured = setpoint if measured is None else np.asarray(measured, float)
        arcs = np.asarray(msg["estimated_arcs"], float)
        if setpoint.shape != (n, t) or measured.shape != (n, t) or arcs.shape != (n, 3):
            raise ConfigError(f"{path}: cycle {k}: the robot's shape changed within the run")
        closed = [float(bool(msg.get("gripper_closed")))] if gripper else []
        state.append(np.concatenate([measured.ravel(), arcs.ravel(), closed]))
        action.append(np.concatenate([setpoint.ravel(), closed]))
        jpeg = frames.get(int(times_ns[k]))
        repeated += jpeg is None
        last = last if jpeg is None else jpeg
        jpegs.append(last)
    if gripper:        # the command of a cycle is the state the gripper is in at the next
        action = np.array(action)
        action[:-1, -1] = action[1:, -1]
    h, w = cv2.imdecode(np.frombuffer(jpegs[0], np.uint8), cv2.IMREAD_COLOR).shape[:2]
    said = [e.text[len(TASK_EVENT):] for e in events if e.text.startswith(TASK_EVENT)]
    return RunEpisode(path, n, t, np.array(state), np.array(action), jpegs, repeated, fps,
                      task or (said[0] if said else DEFAULT_TASK), gripper, (h, w))


def export_lerobot(folders: list[Path], out: Path, task: str | None = None,
                   progress=print) -> dict:
    """Write the runs in folders as one dataset in out. Returns what was written: episodes,
    frames, fps, tasks. ConfigError when the runs cannot share a dataset."""
    runs = [read_run(f, task) for f in folders]
    if not runs:
        raise ConfigError("export lerobot: no runs given")
    first = runs[0]
    gripper = any(r.gripper for r in runs)
    for r in runs[1:]:
        if r.fps != first.fps:
            raise ConfigError(f"{r.path}: {r.fps} Hz, {first.path}: {first.fps} Hz: a dataset "
                              "has one rate (export them apart)")
        if (r.sections, r.tendons) != (first.sections, first.tendons):
            raise ConfigError(f"{r.path}: {r.sections} sections of {r.tendons} tendons, "
                              f"{first.path}: {first.sections} of {first.tendons}: a dataset "
                              "has one robot")
        if r.image_hw != first.image_hw:
            raise ConfigError(f"{r.path}: images of {r.image_hw}, {first.path}: "
                              f"{first.image_hw}: a dataset has one camera")
    state_names, action_names = _names(first.sections, first.tendons, gripper)
    writer = DatasetWriter(out, first.fps, state_names, action_names, first.image_hw)
    frames = 0
    for index, r in enumerate(runs):
        state, action = r.state, r.action
        if gripper and not r.gripper:        # an episode without one: an open gripper
            state = np.column_stack([state, np.zeros(len(state))])
            action = np.column_stack([action, np.zeros(len(action))])
        k = writer.add(Episode(state, action, _rgb_frames(r.jpegs), r.task))
        frames += k
        note = f", {r.repeated_frames} cycles without a frame (the last one repeated)" \
            if r.repeated_frames else ""
        note += ", no gripper (written as open)" if gripper and not r.gripper else ""
        progress(f"episode {index}: {r.path.parent}: {k} frames, "
                 f"task {r.task!r}{note}")
    writer.finish()
    progress(f"wrote {out}: {len(runs)} episodes, {frames} frames at {first.fps} Hz")
    return {"episodes": len(runs), "frames": frames, "fps": first.fps,
            "tasks": sorted({r.task for r in runs})}


def _rgb_frames(jpegs):
    for jpeg in jpegs:
        yield cv2.cvtColor(cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR),
                           cv2.COLOR_BGR2RGB)


def _fps(path: Path, dt_s: np.ndarray) -> int:
    """The run's control rate from its cycles' spacing (integer Hz, as the format has it)."""
    if len(dt_s) == 0:
        raise ConfigError(f"{path}: a single cycle: no rate to give the dataset")
    rate = 1.0 / float(np.median(dt_s))
    fps = int(round(rate))
    if fps < 1 or abs(rate - fps) > 0.02 * fps:
        raise ConfigError(f"{path}: cycles at {rate:.2f} Hz: a dataset's rate is a whole "
                          "number of frames a second")
    return fps


def _names(sections: int, tendons: int, gripper: bool) -> tuple[list[str], list[str]]:
    tendon = [f"section{i + 1}.tendon{j + 1}.length_m"
              for i in range(sections) for j in range(tendons)]
    arcs = [f"section{i + 1}.{what}" for i in range(sections)
            for what in ("length_m", "curvature_per_m", "direction_rad")]
    grip = ["gripper.closed"] if gripper else []
    return tendon + arcs + grip, tendon + grip

