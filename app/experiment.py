"""Headless servo experiments: `python -m app experiment SCENARIO.toml --out DIR`, on whatever
devices the file names.

In simulation the loop runs on a simulated clock through rendered images and real marker
detection; ground truth is read only to report the truth figures, never handed to the estimator
or the controller. On hardware (or a replay camera) it runs on the wall clock: the tendons first
move to the start lengths under the speed limit, then the loop servoes; the truth figures are
null. Ctrl-C holds the robot and writes what the run has.

Writes DIR/metrics.json, DIR/log.csv (one row per control cycle) and DIR/plot.png.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from app.clock import SimClock, WallClock
from app.config import Config, ConfigError, to_dict
from app.control_loop import ControlLoop, CycleRecord, LoopSettings, Mode
from app.devices import open_devices
from app.model import RobotModel, model_from_config
from app.reference import reference_lengths
from app.report_plot import experiment_figure
from app.start_pose import move_to
from core.camera_model import transform_points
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


def reference_features(cfg: Config, model: RobotModel, lengths=None) -> np.ndarray:
    """Reference features of the configured reference shape, checked to be visible."""
    lengths = reference_lengths(cfg, model) if lengths is None else lengths
    feats = model.features_of_lengths(lengths)
    points = model.feature_points_camera(lengths)
    for k, (f, p) in enumerate(zip(feats, points, strict=True)):
        if p[2] <= 0 or not model.intrinsics.contains(f[:2]):
            raise ConfigError(f"reference: the marker of section {k + 1} would be outside the "
                              f"camera image at ({f[0]:.0f}, {f[1]:.0f}) px")
    return feats


def start_lengths(cfg: Config, model: RobotModel) -> np.ndarray:
    if cfg.run.start == "given":
        return np.array(cfg.run.start_tendon_lengths_m, float)
    return model.retracted_lengths()


def run_experiment(cfg: Config, keep_images: bool = False) -> ExperimentResult:
    """Run one servo experiment on the configured devices and compute its metrics."""
    model = model_from_config(cfg)
    ref_lengths = reference_lengths(cfg, model)
    simulated = cfg.devices.simulated
    clock = SimClock() if simulated else WallClock()
    start = start_lengths(cfg, model)
    devices, model = open_devices(cfg, model, clock.now,
                                  start_lengths_m=start if simulated else None)
    with devices:
        ref_feats = reference_features(cfg, model, ref_lengths)
        ref_tips = model.tips_camera(ref_lengths)
        settings = LoopSettings.from_config(cfg)
        if not simulated:
            move_to(devices.actuator, start, cfg.controller.max_tendon_speed_mps, clock,
                    settings.period_s)
        loop = ControlLoop(model, devices.camera, devices.actuator, clock, settings)
        loop.submit("set_reference", ref_feats)
        loop.submit("start")

        cycles = int(round(cfg.run.duration_s * cfg.controller.rate_hz)) + 1
        records: list[CycleRecord] = []
        truth_err = []
        read_ms = []
        fault = None
        wall0 = time.perf_counter()
        t0 = clock.now()
        last_image = None
        try:
            for k in range(cycles):
                clock.sleep_until(t0 + k * settings.period_s)
                tic = time.perf_counter()
                rec = loop.step()
                read_ms.append((time.perf_counter() - tic) * 1e3 - sum(rec.timings_ms.values()))
                if simulated:
                    true_tips = transform_points(model.cam_T_base,
                                                 devices.sim.world.true_tip_poses()[:, :3, 3])
                    truth_err.append(np.linalg.norm(true_tips - ref_tips, axis=1) * 1e3)
                if rec.color_bgr is not None:
                    last_image = rec.color_bgr
                records.append(rec if keep_images else dataclasses.replace(rec, color_bgr=None))
                if rec.mode is Mode.FAULT:
                    if getattr(devices.camera, "ended", None) == "the recording ended":
                        records.pop()   # the replay is over: the run ends, not in a fault
                        break
                    fault = rec.message
                    break
        except KeyboardInterrupt:
            fault = "interrupted by the operator (Ctrl-C): the robot holds"
        wall = time.perf_counter() - wall0
    if not records:
        raise ConfigError("the run recorded no cycle (the camera gave no frame)")
    n = len(records)
    return summarize(records, ref_feats, truth_err_mm=np.array(truth_err[:n]) if simulated
                     else None, read_ms=np.array(read_ms[:n]), wall_s=wall,
                     last_image=last_image, fault=fault)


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
    header = ["time_s", "mode", "commanded", "detect_ms", "estimate_ms", "control_ms",
              "read_ms"]
    for k in range(1, n + 1):
        header += [f"u{k}_px", f"v{k}_px", f"z{k}_m", f"visible{k}", f"ref_u{k}_px",
                   f"ref_v{k}_px", f"ref_z{k}_m", f"err{k}_px", f"err{k}_mm"]
        header += [f"est_l{k}{i}_m" for i in (1, 2, 3)]
        header += [f"cmd_l{k}{i}_m" for i in (1, 2, 3)]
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
                row += [f"{result.true_tip_error_mm[i, k]:.3f}"]
            writer.writerow(row)
