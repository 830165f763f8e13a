"""log.csv, one row per control cycle, written as the cycles come and synced to disk at least once
a second: a run that is killed, even with kill -9, loses at most its last second.

Columns: time_s, mode, commanded, detect_ms, estimate_ms, control_ms, read_ms (the camera's
read), sim_ms (the simulated world's step before the cycle; NaN on hardware), then per section
k: u, v, z, visible, the reference's u, v, z (NaN without one), the pixel and depth errors, the
estimated and commanded tendon lengths, the measured ones (meas_l*, where the actuator measures)
and the true tip error (true_tip_err*, in simulation only)."""

from __future__ import annotations

import csv
import os
import time
from pathlib import Path

import numpy as np

from app.control.loop import CycleRecord

FLUSH_PERIOD_S = 1.0
nan = float("nan")


def header(sections: int, measured: bool, truth: bool, tendons: int = 3) -> list[str]:
    """log.csv's columns; tendons: a section's (its lengths are l{k}1 .. l{k}T)."""
    cols = ["time_s", "mode", "commanded", "detect_ms", "estimate_ms", "control_ms", "read_ms",
            "sim_ms"]
    for k in range(1, sections + 1):
        cols += [f"u{k}_px", f"v{k}_px", f"z{k}_m", f"visible{k}", f"ref_u{k}_px",
                 f"ref_v{k}_px", f"ref_z{k}_m", f"err{k}_px", f"err{k}_mm"]
        tendon = range(1, tendons + 1)
        cols += [f"est_l{k}{i}_m" for i in tendon]
        cols += [f"cmd_l{k}{i}_m" for i in tendon]
        if measured:
            cols += [f"meas_l{k}{i}_m" for i in tendon]
        if truth:
            cols += [f"true_tip_err{k}_mm"]
    return cols


def section_errors(rec: CycleRecord) -> tuple[np.ndarray, np.ndarray]:
    """Each section's image error (px) and depth error (mm, absolute) against the reference
    (NaN without one, or where the marker is unseen): (N,), (N,)."""
    n = rec.features.shape[0]
    ref = rec.reference if rec.reference is not None else np.full((n, 3), np.nan)
    f = rec.features
    return (np.hypot(f[:, 0] - ref[:, 0], f[:, 1] - ref[:, 1]),
            np.abs(np.exp(f[:, 2]) - np.exp(ref[:, 2])) * 1e3)


def row(rec: CycleRecord, read_ms: float | None, truth_err_mm, measured: bool,
        truth: bool) -> list:
    """read_ms None: the record's own (the scheduler's figure)."""
    n = rec.features.shape[0]
    ref = rec.reference if rec.reference is not None else np.full((n, 3), np.nan)
    out = [f"{rec.time_s:.3f}", rec.mode.value, int(rec.commanded)]
    out += [f"{rec.timings_ms.get(s, float('nan')):.3f}"
            for s in ("detect", "estimate", "control")]
    read_ms = rec.read_ms if read_ms is None else read_ms
    out += [f"{nan if v is None else v:.3f}" for v in (read_ms, rec.sim_ms)]
    f = rec.features
    err_px, err_mm = section_errors(rec)
    for k in range(n):
        out += [f"{f[k, 0]:.3f}", f"{f[k, 1]:.3f}", f"{np.exp(f[k, 2]):.5f}",
                int(rec.visible[k]), f"{ref[k, 0]:.3f}", f"{ref[k, 1]:.3f}",
                f"{np.exp(ref[k, 2]):.5f}", f"{err_px[k]:.3f}", f"{err_mm[k]:.3f}"]
        out += [f"{v:.6f}" for v in rec.estimated_lengths_m[k]]
        out += [f"{v:.6f}" for v in rec.setpoint_m[k]]
        if measured:
            out += ([f"{v:.6f}" for v in rec.measured_m[k]] if rec.measured_m is not None
                    else ["nan"] * len(rec.setpoint_m[k]))
        if truth:
            out += [f"{truth_err_mm[k]:.3f}" if truth_err_mm is not None else "nan"]
    return out


class CycleLog:
    """Not thread-safe: one writer (the control thread, or the runner)."""

    def __init__(self, path: str | Path, sections: int, *, measured: bool, truth: bool,
                 tendons: int = 3):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.measured, self.truth = measured, truth
        # Line-buffered: every row reaches the OS whole as it is written (a killed process
        # leaves no half row); fsync once a second covers a power cut.
        self._fh = self.path.open("w", newline="", buffering=1)
        self._writer = csv.writer(self._fh)
        self._writer.writerow(header(sections, measured, truth, tendons))
        self._flushed = time.monotonic()
        self.rows = 0

    def add(self, rec: CycleRecord, read_ms: float | None = None, truth_err_mm=None) -> None:
        self._writer.writerow(row(rec, read_ms, truth_err_mm, self.measured, self.truth))
        self.rows += 1
        if time.monotonic() - self._flushed >= FLUSH_PERIOD_S:
            self.flush()

    def flush(self) -> None:
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._flushed = time.monotonic()

    def close(self) -> None:
        if not self._fh.closed:
            self.flush()
            self._fh.close()
