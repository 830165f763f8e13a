"""The benchmarks' unit of time: one bare full-frame ArUco detection on this machine, today.

The machines drift by 2x from day to day, so every benchmark measures this first and prints its
figures also as multiples of it ("bd"), which compare across days. Bare: the markers found in the
grey 1280x720 frame of the simulated 2-section robot (two markers) with the loop's detector and its
sub-pixel corners (core.perception.detect_markers), on one OpenCV thread; no colour conversion,
no depth.
"""

from __future__ import annotations

import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[2]


class BareDetection:
    """Times bare full-frame detections on rendered frames of the 2-section robot; measure() may
    be called between the parts of a benchmark, so that the unit follows the machine's drift."""

    def __init__(self, seed: int = 7):
        from app.config import load_config
        from app.config.robot_model import model_from_config
        from app.runs.paper_protocol import reference_space
        from core.perception import make_detector
        from drivers.sim.render import RenderParams, SceneRenderer

        cfg = load_config(ROOT / "static" / "scenarios" / "two_sections.toml")
        model = model_from_config(cfg)
        self._renderer = SceneRenderer(model.intrinsics, model.cam_T_base, model.sections,
                                       RenderParams())
        self._space = reference_space(cfg)
        self._rng = np.random.default_rng(seed)
        self._detector = make_detector()
        self.times_ms: list[float] = []

    def measure(self, frames: int = 10, repeats: int = 5) -> float:
        """Add `frames` x `repeats` timings; returns the median of all so far (ms)."""
        from core.perception import detect_markers
        from core.reference_sampler import sample_reference

        threads = cv2.getNumThreads()
        cv2.setNumThreads(1)
        try:
            for _ in range(frames):
                color, _ = self._renderer.render(sample_reference(self._rng, self._space)[0])
                gray = cv2.cvtColor(color, cv2.COLOR_BGR2GRAY)
                detect_markers(gray, self._detector)            # warm
                for _ in range(repeats):
                    t0 = time.perf_counter()
                    detect_markers(gray, self._detector)
                    self.times_ms.append((time.perf_counter() - t0) * 1e3)
        finally:
            cv2.setNumThreads(threads)
        return float(np.median(self.times_ms))


def bare_detection_ms(frames: int = 40, repeats: int = 5) -> float:
    """Median time (ms) of one bare full-frame detection, over `frames` rendered frames."""
    return BareDetection().measure(frames, repeats)


class Units:
    """Formats a time in ms beside its multiple of the bare detection."""

    def __init__(self, bare_ms: float):
        self.bare_ms = bare_ms

    def __call__(self, ms: float) -> str:
        return f"{ms:7.2f} ms = {ms / self.bare_ms:5.2f} bd"

    def header(self) -> str:
        return (f"unit: one bare full-frame ArUco detection (1280x720, one thread) = "
                f"{self.bare_ms:.2f} ms on this machine now (1 bd)")
