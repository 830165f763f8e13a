"""The camera calibration procedure: the robot moves, open loop and under the speed limit,
through a few safe poses within its length stops; at each the markers are observed and
deprojected, and the camera-to-base transform is fitted (core.camera_calibration: straight
poses and the planes of bent ones, which the robot's sag and radius error leave as they are).
A poor fit is refused and nothing is written. The file holds [camera] base_position_m and
base_wxyz, which `--calibration FILE` or `[camera] calibration = FILE` applies. The robot ends
retracted. Beside the file, run.mcap (app.runs.run_mcap) holds every frame observed, its
markers and, as the estimate, the commanded pose through the configured camera (where the
fit's correction shows); /events has each pose and the fit's figures or why it failed; written
also when the fit is refused. `python -m app calibrate camera` (app.cli.calibrate) and the
paper protocol's realistic profile (app.runs.paper_protocol) run it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.config import Config, ConfigError
from app.config.robot_model import model_from_config
from app.control.clock import SimClock, WallClock
from app.control.cycle_record import CycleRecord, Mode
from app.control.scheduling import Scheduling, control_thread, say_on_stderr, say_once
from app.control.start_pose import move_to
from app.devices.factory import open_devices
from core.camera_calibration import calibrate_camera
from core.pcc import bend_from_arc
from core.perception import make_detector, observe
from core.robot_model import RobotModel
from core.rotations import matrix_to_wxyz
from drivers.interfaces import DeviceError

MAX_RESIDUAL_PX = 3.0
MAX_RESIDUAL_MM = 5.0
MISSED_FRAMES_LIMIT = 5


def calibration_poses(model: RobotModel) -> np.ndarray:
    """Tendon lengths (P, N, T) of safe poses that make the camera pose observable: straight
    at four lengths, each section bent about 25 degrees in four directions, and S-shapes. Poses
    outside the stops (or a section's length range) or with a marker outside the image (by
    the configured camera) are left out."""
    n = model.sections
    lo, hi = model.length_min_m, model.length_max_m             # (N,) each section's range
    mid = lo + 0.35 * (hi - lo)
    # Straight at four lengths: they fix the camera but for its turn about the robot's axis
    # (core.camera_calibration), whatever the robot's weight does to it.
    arcs = [[(lo[k] + f * (hi[k] - lo[k]), 0.0, 0.0) for k in range(n)]
            for f in (0.15, 0.35, 0.6, 0.8)]
    for k in range(n):
        for direction in (0.0, 90.0, 180.0, 270.0):
            pose = [(mid[j], 0.0, 0.0) for j in range(n)]
            pose[k] = (mid[k], 0.45 / mid[k], direction)
            arcs.append(pose)
    for direction in (0.0, 90.0):
        arcs.append([(mid[k], 0.4 / mid[k], direction + 180.0 * (k % 2)) for k in range(n)])
    low, high = model.stops_m()
    poses = []
    for pose in arcs:
        a = np.array(pose)
        bend = bend_from_arc(a[:, 0], a[:, 1], np.deg2rad(a[:, 2]))
        lengths = model.lengths_from_bend(bend)
        if np.any(lengths < low) or np.any(lengths > high) or model.part_problems(bend):
            continue
        points = model.feature_points_camera(lengths)
        feats = model.features_of_lengths(lengths)
        if np.all(points[:, 2] > 0) and np.all(model.intrinsics.contains(feats[:, :2])):
            poses.append(lengths)
    return np.array(poses)


@dataclass(frozen=True)
class _Settings:
    period_s: float


class PoseObservation:
    """What the scheduler paces at one calibration pose: settle_s of waiting (the actuator
    polled every period, so that a bus watchdog stays fed), then one frame a period until
    frames_per_pose frames were observed. `done` then; `error` if the camera gave no frame."""

    def __init__(self, devices, model: RobotModel, clock, period_s: float, settle_s: float,
                 frames_per_pose: int, detector, pose_m: np.ndarray | None = None,
                 listen=None, label: str | None = None):
        """pose_m: (N, 3) the pose's tendon lengths; listen: called with a CycleRecord of every
        frame observed (the pose as the estimate, mode idle, label as its message)."""
        self.devices, self.model, self.clock = devices, model, clock
        self.pose_m, self.listen, self.label = pose_m, listen, label
        self.actuator = devices.actuator
        self.settings = _Settings(period_s)
        self.first_read_s = clock.now() + settle_s + period_s
        self.frames_per_pose = frames_per_pose
        self.detector = detector
        self.seen: list[np.ndarray] = []
        self.missed = 0
        self.done = False
        self.error: BaseException | None = None

    def submit(self, command: str, payload=None) -> None:
        if command in ("stop", "fault"):
            self.fault("stopped" if command == "stop" else str(payload))

    def fault(self, reason: str) -> None:
        if not self.done:
            self.done, self.error = True, DeviceError(f"calibration: {reason}")

    def step(self):
        """One period; never raises (a device error ends the observation with it)."""
        if self.done:
            return None
        try:
            if self.clock.now() < self.first_read_s - 1e-9:
                self.actuator.poll()
                return None
            frame = self.devices.camera.read(1.0)
            if frame is None:
                # A camera drops a frame now and then (USB, a busy host): only a camera that
                # gives none several periods in a row has stopped.
                self.missed += 1
                if self.missed >= MISSED_FRAMES_LIMIT:
                    raise DeviceError(f"calibration: the camera gave no frame "
                                      f"{MISSED_FRAMES_LIMIT} times in a row")
                return None
            self.missed = 0
            m = self.model
            obs = observe(frame.color_bgr, frame.depth_raw, frame.depth_scale_m, m.sections,
                          self.detector, m.intrinsics)
            self.seen.append(np.where(obs.visible[:, None], obs.features, np.nan))
            self.done = len(self.seen) >= self.frames_per_pose
            if self.listen is not None:
                self.listen(self._record(frame, obs))
        except Exception as exc:  # noqa: BLE001 - handed to observe_poses' caller
            self.done, self.error = True, exc
        return None


    def _record(self, frame, obs) -> CycleRecord:
        accepted = np.asarray(self.actuator.accepted(), float)
        pose = accepted if self.pose_m is None else np.asarray(self.pose_m, float)
        return CycleRecord(
            time_s=self.clock.now(), frame_time_s=frame.timestamp_s, mode=Mode.IDLE,
            message=self.label, features=obs.features, visible=obs.visible, reference=None,
            estimated_lengths_m=pose,
            estimated_bend=self.model.bend_from_lengths(pose),
            setpoint_m=accepted, commanded=False, color_bgr=frame.color_bgr,
            depth_raw=frame.depth_raw, depth_scale_m=frame.depth_scale_m,
            marker_corners=obs.corners, measured_m=self.actuator.measured())


@dataclass
class Observations:
    """features (P, N, 3) and visible (P, N) of the poses; the model with the camera's own
    intrinsics; the recording (still open: the caller adds the fit and closes it) or None;
    end_s: the clock's time at the end."""
    features: np.ndarray
    visible: np.ndarray
    model: RobotModel
    recording: object | None
    end_s: float


def observe_poses(cfg: Config, model: RobotModel, poses: np.ndarray, settle_s: float,
                  frames_per_pose: int = 5, progress=print,
                  mcap_path: Path | None = None) -> Observations:
    """Move through the poses and observe the markers, each frame into run.mcap at mcap_path
    (None: none)."""
    from app.runs.run_mcap import RunMcap

    simulated = cfg.devices.simulated
    clock = SimClock() if simulated else WallClock()
    devices, model = open_devices(cfg, model, clock.now,
                                  start_lengths_m=model.retracted_lengths() if simulated
                                  else None)
    detector = make_detector()
    scheduling, say = Scheduling.from_config(cfg), say_once(say_on_stderr)
    speed = cfg.controller.max_tendon_speed_mps
    period = 1.0 / cfg.controller.rate_hz
    features = np.full((*poses.shape[:2], 3), np.nan)     # (P, N, [u, v, log Z])
    visible = np.zeros(poses.shape[:2], bool)
    recording = (None if mcap_path is None else
                 RunMcap.for_loop(mcap_path, model, cfg.record, clock))
    try:
        with devices:
            for p, lengths in enumerate(poses):
                move_to(devices.actuator, lengths, speed, clock, period,
                        scheduling=scheduling)
                # The label is each frame's message: /events has it once a pose.
                label = f"calibration: pose {p + 1} of {len(poses)}"
                pose = PoseObservation(devices, model, clock, period, settle_s,
                                       frames_per_pose, detector, pose_m=lengths,
                                       listen=None if recording is None else recording.add,
                                       label=label)
                control_thread(pose, scheduling, devices.world_step, say).run(
                    until=lambda _rec, pose=pose: pose.done)
                if pose.error is not None:
                    raise pose.error
                seen = np.array(pose.seen)
                ok = np.all(np.isfinite(seen), axis=2).sum(axis=0) >= (frames_per_pose + 1) // 2
                features[p] = np.nanmedian(np.where(ok[None, :, None], seen, 0.0), axis=0)
                visible[p] = ok
                progress(f"pose {p + 1}/{len(poses)}: {int(ok.sum())}/{model.sections} "
                         "markers seen")
            move_to(devices.actuator, model.retracted_lengths(), speed, clock, period,
                    scheduling=scheduling)
    except BaseException as exc:
        if recording is not None:
            recording.event(clock.now(), f"calibration failed: {exc}", error=True)
            recording.close()
        raise
    return Observations(features, visible, model, recording, clock.now())


def calibrate_camera_command(cfg: Config, out: Path, settle_s: float, progress=print) -> int:
    model = model_from_config(cfg)
    poses = calibration_poses(model)
    if len(poses) < 4:
        raise ConfigError("calibrate camera: fewer than 4 safe poses keep every marker in the "
                          "image: check [camera] and the length stops")
    from app.runs.run_mcap import mcap_available

    no_mcap = mcap_available()
    if no_mcap:
        progress(no_mcap)
    mcap_path = None if no_mcap else out.parent / "run.mcap"
    out.parent.mkdir(parents=True, exist_ok=True)
    seen = observe_poses(cfg, model, poses, settle_s, progress=progress, mcap_path=mcap_path)
    try:
        written = _fit_and_write(seen, poses, out, progress)
    finally:
        if seen.recording is not None:
            seen.recording.close()
            progress(f"wrote {mcap_path}")
    return written



# A simulated robot is at rest a second after a move; a run calibrating first (the lab's
# protocol, app.runs.paper_protocol) waits that long at each pose.
PROTOCOL_SETTLE_S = 1.0


def calibrate_first(cfg: Config, out: Path, progress=print) -> Path | None:
    """The lab's first step where the camera is not where its configuration says: `calibrate
    camera` into out; out, or None when the fit was refused (the runs then servo through the
    configured camera)."""
    return out if calibrate_camera_command(cfg, out, PROTOCOL_SETTLE_S, progress) == 0 else None

def _radii_mm(radii_m) -> str:
    """One radius, or each section's, in mm."""
    mm = np.asarray(radii_m, float) * 1e3
    return f"{mm[0]:.2f} mm" if np.ptp(mm) == 0 else "/".join(f"{r:.2f}" for r in mm) + " mm"


def _fit_and_write(seen: Observations, poses: np.ndarray, out: Path, progress) -> int:
    model = seen.model

    def say(text: str, error: bool = False) -> None:
        progress(text)
        if seen.recording is not None:
            seen.recording.event(seen.end_s, text, error)

    try:
        result = calibrate_camera(poses, seen.features, seen.visible, model.intrinsics,
                                  model.tendons, model.marker_offset_m, model.cam_T_base)
    except ValueError as exc:
        say(f"calibration failed: {exc}", error=True)
        return 1
    say(f"fit over {result.markers} markers: reprojection {result.residual_px_rms:.2f} px "
        f"rms ({result.residual_px_max:.2f} max), 3-D {result.residual_mm_rms:.2f} mm rms; "
        f"effective tendon radius {_radii_mm(model.tendon_radius_m * result.radius_scale)} "
        f"(configured {_radii_mm(model.tendon_radius_m)}); the rotation about the robot's "
        + ("axis from the bent poses" if result.axis_rotation_fitted else
           f"axis kept as configured (the bent poses fix it to "
           f"{result.axis_rotation_se_deg:.2f} deg only)"))
    if result.residual_px_rms > MAX_RESIDUAL_PX or result.residual_mm_rms > MAX_RESIDUAL_MM:
        say(f"refused: the fit is poor (limits {MAX_RESIDUAL_PX:g} px, "
            f"{MAX_RESIDUAL_MM:g} mm rms); nothing written", error=True)
        return 1
    position = result.cam_T_base[:3, 3]
    wxyz = matrix_to_wxyz(result.cam_T_base[:3, :3])
    out.write_text(
        f"# Camera calibration by `python -m app calibrate camera`, "
        f"{time.strftime('%Y-%m-%d %H:%M')}.\n"
        "# Apply it with --calibration FILE or [camera] calibration = FILE.\n"
        "[camera]\n"
        f"base_position_m = [{', '.join(f'{v:.6f}' for v in position)}]\n"
        f"base_wxyz = [{', '.join(f'{v:.8f}' for v in wxyz)}]\n\n"
        "[calibration]\n"
        f"markers = {result.markers}\n"
        f"residual_px_rms = {result.residual_px_rms:.3f}\n"
        f"residual_mm_rms = {result.residual_mm_rms:.3f}\n"
        + (f"tendon_radius_m = {model.tendon_radius_m[0] * result.radius_scale:.6f}\n"
           if np.ptp(model.tendon_radius_m) == 0 else "")
        + f"tendon_radius_scale = {result.radius_scale:.6f}\n")
    say(f"wrote {out}: base_position_m {np.round(position, 4).tolist()}, base_wxyz "
        f"{np.round(wxyz, 5).tolist()}")
    return 0
