"""A run's results in the experiment formats, shared by the headless runner and the app's
recorder: metrics.json (core.metrics' figures, plus truth where the simulation knows it),
log.csv (one row per control cycle), config.json and plot.png. The truth columns exist only for
simulated runs; the measured tendon lengths only where the actuator measures them."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from app.config import Config, to_dict
from app.control.cycle_log import CycleLog
from app.control.loop import CycleRecord
from app.runs.plot import experiment_figure
from core.metrics import error_norms, servo_metrics


@dataclass
class ExperimentResult:
    metrics: dict
    records: list[CycleRecord]
    times_s: np.ndarray
    features: np.ndarray       # (K, N, 3), forward-filled over lost frames
    reference: np.ndarray      # (N, 3)
    true_tip_error_mm: np.ndarray   # (K, N) true tip -> reference tip distances
    read_ms: np.ndarray        # (K,) camera read time (NaN where not measured)
    sim_ms: np.ndarray         # (K,) the simulated world's step before each cycle (NaN: none)
    last_image: np.ndarray | None
    fault: str | None


def summarize(records: list[CycleRecord], reference: np.ndarray, *, wall_s: float,
              last_image=None, truth_err_mm=None, fault=None,
              estimate_backbone_mm=None) -> ExperimentResult:
    """The metrics.json figures of a run's cycle records against one reference (N, 3).

    truth_err_mm (K, N): true tip -> reference tip distances, known only in simulation (None on
    hardware: metrics.json then has "truth": null). estimate_backbone_mm (K,): the estimated
    backbone's mean distance to the true one (core.backbone_error), each cycle: its mean over
    the run is truth's estimate_backbone_mm, the state estimate's own error. The camera's read
    and the simulated world's step come from the records (the scheduler's figures); "sim_ms" is
    in metrics.json when the world was simulated."""
    times = np.array([r.time_s for r in records])
    feats = _forward_fill(np.array([r.features for r in records]), reference)
    metrics = servo_metrics(times, feats, reference)
    tail = times >= times[-1] - 2.0 + 1e-9
    truth = None
    if truth_err_mm is not None:
        truth = np.asarray(truth_err_mm, float)
        metrics["truth"] = {"tip_error_mm": float(np.mean(truth[tail, -1])),
                            "shape_error_mm": float(np.mean(truth[tail].max(axis=1)))}
        if estimate_backbone_mm is not None and len(estimate_backbone_mm):
            metrics["truth"]["estimate_backbone_mm"] = float(np.mean(estimate_backbone_mm))
    else:
        metrics["truth"] = None
    cycle_ms = np.array([sum(r.timings_ms.get(s, 0.0) for s in ("detect", "estimate", "control"))
                         for r in records])
    read_ms = np.array([np.nan if r.read_ms is None else r.read_ms for r in records])
    sim_ms = np.array([np.nan if r.sim_ms is None else r.sim_ms for r in records])
    if np.any(np.isfinite(sim_ms)):
        metrics["sim_ms"] = {"p50": float(np.nanpercentile(sim_ms, 50)),
                             "p99": float(np.nanpercentile(sim_ms, 99))}
    # The tracking's own time (markers found, or the markerless fit): issue 22's figure.
    detect_ms = np.array([r.timings_ms.get("detect", np.nan) for r in records])
    metrics.update({
        "cycle_ms": {"p50": float(np.percentile(cycle_ms, 50)),
                     "p99": float(np.percentile(cycle_ms, 99))},
        "detect_ms": ({"p50": float(np.nanpercentile(detect_ms, 50)),
                       "p99": float(np.nanpercentile(detect_ms, 99))}
                      if np.any(np.isfinite(detect_ms)) else None),
        "cycles": len(records),
        "markers_lost": int(sum(int(np.sum(~r.visible)) for r in records)),
        "markers_rejected": dict(records[-1].rejections),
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
        read_ms, sim_ms, last_image, fault)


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


def write_outputs(cfg: Config, result: ExperimentResult, out_dir: Path, title: str,
                  write_log: bool = True) -> None:
    """metrics.json, config.json, plot.png and (unless it was streamed) log.csv."""
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "metrics.json").write_text(json.dumps(result.metrics, indent=2) + "\n")
    (out_dir / "config.json").write_text(json.dumps(to_dict(cfg), indent=2) + "\n")
    if write_log:
        write_log_csv(out_dir / "log.csv", result)
    if result.last_image is not None:
        norms = error_norms(result.features, result.reference)
        fig = experiment_figure(result.times_s, norms, result.features, result.reference,
                                result.last_image, title)
        cv2.imwrite(str(out_dir / "plot.png"), fig)


def write_log_csv(path: Path, result: ExperimentResult) -> None:
    """log.csv of a finished run (app.control.cycle_log's columns)."""
    log = CycleLog(path, result.reference.shape[0], truth=result.metrics.get("truth") is not None,
                   measured=any(r.measured_m is not None for r in result.records),
                   tendons=result.records[0].setpoint_m.shape[1] if result.records else 3)
    try:
        for i, rec in enumerate(result.records):
            log.add(rec, result.read_ms[i], result.true_tip_error_mm[i])
    finally:
        log.close()
