"""Recording a run of the app to a folder, in the experiment runner's formats: config.json,
log.csv (one row per control cycle), metrics.json, plot.png, video.mp4 of the overlaid
camera image as the operator saw it, and run.mcap (app.runs.run_mcap).

Cycle records arrive from the control thread (cheap: appended under a lock); a writer thread
streams them to log.csv and flushes it every second, so that a killed app loses at most a
second of its log; video frames come from the UI thread, under a lock that close() takes too.
The metrics are computed at close against the reference of the last recorded cycle, over the
cycles that servoed to it (a new goal mid-recording starts the metrics' span anew).
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import cv2
import numpy as np

from app.config import Config, to_dict
from app.control.cycle_log import FLUSH_PERIOD_S, CycleLog
from app.control.cycle_record import without_images
from app.control.loop import CycleRecord
from app.runs.results import summarize, write_outputs
from app.runs.run_mcap import RunMcap, mcap_available
from core.robot_model import RobotModel


class RunRecorder:
    def __init__(self, folder: str | Path, cfg: Config, video_fps: float,
                 sections: int | None = None, measured: bool = False, truth: bool = True,
                 mcap: tuple[RobotModel, object] | None = None, gripper=None):
        """mcap: (the model, the loop's clock) to write run.mcap too (app.runs.run_mcap,
        RunMcap.for_loop: on the wall clock what its writer cannot take is dropped), with
        the gripper's state when there is one."""
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.mcap = (None if mcap is None or mcap_available() else
                     RunMcap.for_loop(self.folder / "run.mcap", mcap[0], cfg.record, mcap[1],
                                      gripper=gripper))
        self.cfg = cfg
        self._lock = threading.Lock()
        self._video_lock = threading.Lock()
        self._records: list[CycleRecord] = []
        self._truth: list[np.ndarray | None] = []
        self._written = 0
        self._video: cv2.VideoWriter | None = None
        self._video_fps = video_fps
        self._last_image = None
        self._closed = False
        self._wall0 = time.perf_counter()
        (self.folder / "config.json").write_text(json.dumps(to_dict(cfg), indent=2) + "\n")
        self._log = CycleLog(self.folder / "log.csv", sections or cfg.robot.sections,
                             measured=measured, truth=truth,
                             tendons=cfg.robot.values("tendons")[0])
        self._halt = threading.Event()
        self._writer = threading.Thread(target=self._write_loop, name="recorder-log",
                                        daemon=True)
        self._writer.start()

    def add_cycle(self, record: CycleRecord, truth_err_mm: np.ndarray | None = None,
                  true_backbone_m: np.ndarray | None = None) -> None:
        if self.mcap is not None:
            self.mcap.add(record, true_backbone_m)
        with self._lock:
            if record.color_bgr is not None:
                self._last_image = record.color_bgr
            self._records.append(without_images(record))
            self._truth.append(truth_err_mm)

    def add_frame(self, image_bgr: np.ndarray) -> None:
        with self._video_lock:
            if self._closed:
                return
            if self._video is None:
                h, w = image_bgr.shape[:2]
                self._video = cv2.VideoWriter(str(self.folder / "video.mp4"),
                                              cv2.VideoWriter_fourcc(*"mp4v"), self._video_fps,
                                              (w, h))
            self._video.write(np.ascontiguousarray(image_bgr))

    def _write_pending(self) -> None:
        with self._lock:
            pending = list(zip(self._records[self._written:], self._truth[self._written:],
                               strict=True))
            self._written = len(self._records)
        for rec, truth in pending:
            self._log.add(rec, truth_err_mm=truth)
        self._log.flush()

    def _write_loop(self) -> None:
        while not self._halt.wait(FLUSH_PERIOD_S / 2):
            self._write_pending()

    def close(self) -> dict | None:
        """Write the files; returns the metrics (None if no cycle servoed to a reference)."""
        with self._video_lock:
            self._closed = True
            if self._video is not None:
                self._video.release()
        self._halt.set()
        self._writer.join(2.0)
        self._write_pending()
        self._log.close()
        if self.mcap is not None:
            self.mcap.close()
        with self._lock:
            records, truth = list(self._records), list(self._truth)
        with_ref = [i for i, r in enumerate(records) if r.reference is not None]
        if not with_ref:
            (self.folder / "metrics.json").write_text("null\n")
            return None
        reference = records[with_ref[-1]].reference
        same = [r.reference is not None and np.array_equal(r.reference, reference)
                for r in records]
        span = [i for i in range(same.index(True), len(records)) if same[i]]
        chosen = [records[i] for i in span]
        truths = [truth[i] for i in span]
        truth_arr = None if any(t is None for t in truths) else np.array(truths)
        result = summarize(chosen, reference, wall_s=time.perf_counter() - self._wall0,
                           last_image=self._last_image, truth_err_mm=truth_arr)
        write_outputs(self.cfg, result, self.folder, f"recorded run: {self.folder.name}",
                      write_log=False)
        return result.metrics
