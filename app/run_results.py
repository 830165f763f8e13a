"""A run's results in the experiment formats, shared by the headless runner and the app's
recorder: metrics.json (core.metrics' figures, plus truth where the simulation knows it),
log.csv (one row per control cycle), config.json and plot.png. The truth columns exist only for
simulated runs; the measured tendon lengths only where the actuator measures them."""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from app.config import Config, to_dict
from app.control_loop import CycleRecord
from app.report_plot import experiment_figure
from core.metrics import error_norms, servo_metrics


@dataclass
class ExperimentResult:
    metrics: dict
    records: list[CycleRecord]
    times_s: np.ndarray
    features: np.ndarray       # (K, N, 3), forward-filled over lost frames
    reference: np.ndarray      # (N, 3)
    true_tip_error_mm: np.ndarray   # (K, N) true tip -> reference tip distances
    read_ms: np.ndarray        # (K,) camera read time (the render, in simulation)
    last_image: np.ndarray | None
    fault: str | None


def summarize(records: list[CycleRecord], reference: np.ndarray, *, wall_s: float,
              last_image=None, truth_err_mm=None, read_ms=None, fault=None) -> ExperimentResult:
    """The metrics.json figures of a run's cycle records against one reference (N, 3).

    truth_err_mm (K, N): true tip -> reference tip distances, known only in simulation (None on
    hardware: metrics.json then has "truth": null)."""
    times = np.array([r.time_s for r in records])
    feats = _forward_fill(np.array([r.features for r in records]), reference)
    metrics = servo_metrics(times, feats, reference)
    tail = times >= times[-1] - 2.0 + 1e-9
    truth = None
    if truth_err_mm is not None:
        truth = np.asarray(truth_err_mm, float)
        metrics["truth"] = {"tip_error_mm": float(np.mean(truth[tail, -1])),
                            "shape_error_mm": float(np.mean(truth[tail].max(axis=1)))}
    else:
        metrics["truth"] = None
    cycle_ms = np.array([sum(r.timings_ms.get(s, 0.0) for s in ("detect", "estimate", "control"))
                         for r in records])
    metrics.update({
        "cycle_ms": {"p50": float(np.percentile(cycle_ms, 50)),
                     "p99": float(np.percentile(cycle_ms, 99))},
        "cycles": len(records),
        "markers_lost": int(sum(int(np.sum(~r.visible)) for r in records)),
        "sim_seconds": float(times[-1] - times[0]),
        "wall_seconds": wall_s,
    })
    if fault is not None:
        metrics["converged"] = False
        metrics["fault"] = fault
    n = len(records)
    return ExperimentResult(
        metrics, records, times, feats, reference,
        np.full((n, reference.shape[0]), np.nan) if truth is None else truth,
        np.full(n, np.nan) if read_ms is None else np.asarray(read_ms), last_image, fault)


def _forward_fill(features: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Replace NaN rows (marker not seen) by the last seen value; before any, by the next one."""
    out = features.copy()
    for k in range(out.shape[1]):
        seen = np.all(np.isfinite(out[:, k]), axis=1)
        if not seen.any():
            out[:, k] = fallback[k]
            continue
        idx = np.where(seen, np.arange(len(out)), -1)
        idx = np.maximum.accumulate(idx)
        idx[idx < 0] = np.flatnonzero(seen)[0]
        out[:, k] = out[idx, k]
    return out


def write_outputs(cfg: Config, result: ExperimentResult, out_dir: Path, title: str) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "metrics.json").write_text(json.dumps(result.metrics, indent=2) + "\n")
    (out_dir / "config.json").write_text(json.dumps(to_dict(cfg), indent=2) + "\n")
    write_log_csv(out_dir / "log.csv", result)
    if result.last_image is not None:
        norms = error_norms(result.features, result.reference)
        fig = experiment_figure(result.times_s, norms, result.features, result.reference,
                                result.last_image, title)
        cv2.imwrite(str(out_dir / "plot.png"), fig)


def write_log_csv(path: Path, result: ExperimentResult) -> None:
    n = result.reference.shape[0]
    truth = result.metrics.get("truth") is not None
    measured = any(r.measured_m is not None for r in result.records)
    header = ["time_s", "mode", "commanded", "detect_ms", "estimate_ms", "control_ms",
              "read_ms"]
    for k in range(1, n + 1):
        header += [f"u{k}_px", f"v{k}_px", f"z{k}_m", f"visible{k}", f"ref_u{k}_px",
                   f"ref_v{k}_px", f"ref_z{k}_m", f"err{k}_px", f"err{k}_mm"]
        header += [f"est_l{k}{i}_m" for i in (1, 2, 3)]
        header += [f"cmd_l{k}{i}_m" for i in (1, 2, 3)]
        if measured:
            header += [f"meas_l{k}{i}_m" for i in (1, 2, 3)]
        if truth:
            header += [f"true_tip_err{k}_mm"]
    ref = result.reference
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        for i, rec in enumerate(result.records):
            row = [f"{rec.time_s:.3f}", rec.mode.value, int(rec.commanded)]
            row += [f"{rec.timings_ms.get(s, float('nan')):.3f}"
                    for s in ("detect", "estimate", "control")]
            row += [f"{result.read_ms[i]:.3f}"]
            f = rec.features
            for k in range(n):
                duv = np.hypot(*(f[k, :2] - ref[k, :2]))
                dz = (np.exp(f[k, 2]) - np.exp(ref[k, 2])) * 1e3
                row += [f"{f[k, 0]:.3f}", f"{f[k, 1]:.3f}", f"{np.exp(f[k, 2]):.5f}",
                        int(rec.visible[k]), f"{ref[k, 0]:.3f}", f"{ref[k, 1]:.3f}",
                        f"{np.exp(ref[k, 2]):.5f}", f"{duv:.3f}", f"{abs(dz):.3f}"]
                row += [f"{v:.6f}" for v in rec.estimated_lengths_m[k]]
                row += [f"{v:.6f}" for v in rec.setpoint_m[k]]
                if measured:
                    row += ([f"{v:.6f}" for v in rec.measured_m[k]] if rec.measured_m is not None
                            else ["nan"] * 3)
                if truth:
                    row += [f"{result.true_tip_error_mm[i, k]:.3f}"]
            writer.writerow(row)
