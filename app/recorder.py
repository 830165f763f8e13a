"""Recording a run of the app to a folder, in the experiment runner's formats: config.json,
log.csv (one row per control cycle), metrics.json, plot.png, and video.mp4 of the overlaid
camera image as the operator saw it.

Cycle records arrive from the control thread (cheap: appended under a lock); video frames from
the UI thread. The metrics are computed against the reference of the last recorded cycle, over
the cycles that servoed to it (a new goal mid-recording starts the metrics' span anew).
"""

from __future__ import annotations

import dataclasses
import json
import threading
import time
from pathlib import Path

import cv2
import numpy as np

from app.config import Config, to_dict
from app.control_loop import CycleRecord
from app.run_results import summarize, write_outputs


class RunRecorder:
    def __init__(self, folder: str | Path, cfg: Config, video_fps: float):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.cfg = cfg
        self._lock = threading.Lock()
        self._records: list[CycleRecord] = []
        self._truth: list[np.ndarray | None] = []
        self._video: cv2.VideoWriter | None = None
        self._video_fps = video_fps
        self._last_image = None
        self._wall0 = time.perf_counter()
        (self.folder / "config.json").write_text(json.dumps(to_dict(cfg), indent=2) + "\n")

    def add_cycle(self, record: CycleRecord, truth_err_mm: np.ndarray | None = None) -> None:
        with self._lock:
            if record.color_bgr is not None:
                self._last_image = record.color_bgr
            self._records.append(dataclasses.replace(record, color_bgr=None))
            self._truth.append(truth_err_mm)

    def add_frame(self, image_bgr: np.ndarray) -> None:
        if self._video is None:
            h, w = image_bgr.shape[:2]
            self._video = cv2.VideoWriter(str(self.folder / "video.mp4"),
                                          cv2.VideoWriter_fourcc(*"mp4v"), self._video_fps, (w, h))
        self._video.write(np.ascontiguousarray(image_bgr))

    def close(self) -> dict | None:
        """Write the files; returns the metrics (None if no cycle servoed to a reference)."""
        if self._video is not None:
            self._video.release()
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
        write_outputs(self.cfg, result, self.folder, f"recorded run: {self.folder.name}")
        return result.metrics
