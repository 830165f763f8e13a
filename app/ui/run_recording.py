"""Recording from the app (the Record button, --record): one app.runs.recorder.RunRecorder at a
time, fed every cycle by the control thread and every streamed image by the UI thread; in
simulation each cycle carries the truth columns (the simulated plant's true tips against the
run's reference), which only the record uses."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np

from app.config import Config
from app.control.clock import WallClock
from app.control.loop import CycleRecord
from app.devices.sim import SimDevices
from app.runs.recorder import RunRecorder
from app.runs.run_mcap import TASK_EVENT
from core.camera_model import transform_points
from core.robot_model import RobotModel

# What a recording from the app is, as a dataset's task text (`export lerobot --task` names
# another).
APP_TASK = "reach the operator's goals"


class RunRecording:
    def __init__(self, cfg: Config, model: RobotModel, sim: SimDevices | None, clock=None,
                 gripper=None):
        """clock: the loop's (app.control.clock; run.mcap's times are it, from the Unix time
        of its zero); None: no run.mcap events. gripper: the app's, whose state run.mcap's
        /servo records."""
        self.cfg = cfg
        self.model = model
        self._sim = sim
        self._clock = clock
        self._gripper = gripper
        self._lock = threading.Lock()
        self._recorder: RunRecorder | None = None
        self.reference_tips: np.ndarray | None = None   # (N, 3) camera frame, of the run
        self.reference_bend: np.ndarray | None = None   # (N, 3) the run's reference shape
        self.goal_base_m: np.ndarray | None = None      # (3,) its goal, in the base frame
        self._last_error: str | None = None             # the last stopped recording's
        self.lerobot = cfg.record.lerobot                # each recording as a dataset too
        self.dataset_note: str | None = None             # what its export said

    @property
    def mcap_error(self) -> str | None:
        """Why the recording's run.mcap is not being written (a full disk, its writer gone):
        the one going, else the last one stopped; None when it is fine."""
        recorder = self._recorder
        if recorder is not None and recorder.mcap is not None:
            return recorder.mcap.error
        return self._last_error

    @property
    def folder(self) -> Path | None:
        recorder = self._recorder
        return None if recorder is None else recorder.folder

    def start(self, folder: Path) -> Path:
        """Record to folder (a new one beside it if it is not empty); returns where."""
        if folder.exists() and any(folder.iterdir()):
            folder = folder.with_name(f"{folder.name}-{time.strftime('%Y%m%d-%H%M%S')}")
        recorder = RunRecorder(folder, self.cfg, self.cfg.app.stream_fps, self.model.sections,
                               measured=self._sim is None, truth=self._sim is not None,
                               mcap=(self.model, self._clock or WallClock()),
                               gripper=self._gripper)
        if recorder.mcap is not None:
            recorder.mcap.set_scene(self.reference_bend, self.goal_base_m)
            if self._clock is not None:      # the episode's task, for `export lerobot`
                recorder.mcap.event(self._clock.now(), f"{TASK_EVENT}{APP_TASK}")
        with self._lock:
            self._recorder = recorder
            self._last_error = None
        return folder

    def event(self, text: str) -> None:
        """An operator's action, into the recording's run.mcap (/events), if one is going."""
        recorder = self._recorder
        if recorder is not None and recorder.mcap is not None and self._clock is not None:
            recorder.mcap.event(self._clock.now(), text)

    def set_reference(self, tips_camera_m) -> None:
        """The tips (N, 3) in the camera frame of the reference the operator started: for the
        truth columns."""
        self.reference_tips = tips_camera_m

    def set_scene(self, reference_bend, goal_base_m=None) -> None:
        """The reference shape (bend (N, 3)) and goal (3,) m, base frame, for run.mcap's shape
        (app.runs.run_mcap.RunMcap.set_scene): kept for a recording started later."""
        self.reference_bend, self.goal_base_m = reference_bend, goal_base_m
        recorder = self._recorder
        if recorder is not None and recorder.mcap is not None:
            recorder.mcap.set_scene(reference_bend, goal_base_m)

    def stop(self) -> tuple[Path | None, dict | None]:
        """Write the recording; (its folder, its metrics or None)."""
        with self._lock:
            recorder, self._recorder = self._recorder, None
        if recorder is None:
            return None, None
        metrics = recorder.close()
        self._last_error = None if recorder.mcap is None else recorder.mcap.error
        self.dataset_note = self._export(recorder.folder) if self.lerobot else None
        return recorder.folder, metrics

    @staticmethod
    def _export(folder: Path) -> str:
        """The recording as a one-episode LeRobot dataset in folder/lerobot; what it did, in
        words (a failure is said, never raised: the recording itself is written)."""
        from app.runs.lerobot_dataset import dataset_available

        missing = dataset_available()
        if missing:
            return f"no LeRobot dataset: {missing}"
        from app.runs.lerobot_export import export_lerobot

        try:
            done = export_lerobot([folder], folder / "lerobot", progress=lambda _m: None)
        except Exception as exc:  # noqa: BLE001 - said on the panel; the recording stands
            return f"no LeRobot dataset: {type(exc).__name__}: {exc}"
        return f"LeRobot dataset: {folder / 'lerobot'} ({done['frames']} frames)"

    def add_frame(self, image_bgr: np.ndarray) -> None:
        recorder = self._recorder
        if recorder is not None:
            recorder.add_frame(image_bgr)

    def on_cycle(self, record: CycleRecord) -> None:
        """Runs on the control thread after every cycle: keep it short."""
        recorder = self._recorder
        if recorder is None:
            return
        truth = None
        tips = self.reference_tips
        if tips is not None and record.reference is not None and self._sim is not None:
            true_tips = transform_points(self.model.cam_T_base,
                                         self._sim.plant.true_tip_poses()[:, :3, 3])
            truth = np.linalg.norm(true_tips - tips, axis=1) * 1e3
        backbone = None
        if self._sim is not None and recorder.mcap is not None:
            backbone = self._sim.plant.backbone(0.01).points_m
        recorder.add_cycle(record, truth, backbone)
