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


def bare_detection_ms(frames: int = 40, repeats: int = 5) -> float:
    """Median time (ms) of one bare full-frame detection, over `frames` rendered frames."""
    from app.config import load_config
    from app.model import model_from_config
    from app.paper_protocol import reference_space
    from core.perception import detect_markers, make_detector
    from core.references import sample_reference
    from drivers.sim_render import RenderParams, SceneRenderer

    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        cfg = load_config(ROOT / "static" / "scenarios" / "two_sections.toml")
        model = model_from_config(cfg)
        renderer = SceneRenderer(model.intrinsics, model.cam_T_base, model.sections,
                                 RenderParams())
        space = reference_space(cfg)
        rng = np.random.default_rng(7)
        detector = make_detector()
        times = []
        for _ in range(frames):
            color, _ = renderer.render(sample_reference(rng, space)[0])
            gray = cv2.cvtColor(color, cv2.COLOR_BGR2GRAY)
            detect_markers(gray, detector)            # warm
            for _ in range(repeats):
                t0 = time.perf_counter()
                detect_markers(gray, detector)
                times.append(time.perf_counter() - t0)
        return float(np.median(times) * 1e3)
    finally:
        cv2.setNumThreads(threads)


class Units:
    """Formats a time in ms beside its multiple of the bare detection."""

    def __init__(self, bare_ms: float):
        self.bare_ms = bare_ms

    def __call__(self, ms: float) -> str:
        return f"{ms:7.2f} ms = {ms / self.bare_ms:5.2f} bd"

    def header(self) -> str:
        return (f"unit: one bare full-frame ArUco detection (1280x720, one thread) = "
                f"{self.bare_ms:.2f} ms on this machine now (1 bd)")
