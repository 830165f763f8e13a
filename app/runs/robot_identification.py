"""`python -m app identify`: a robot file fitted to a recording of tendon pulls and tracked tips
(core.identification), with its report; and the tips a fitted file predicts (--predict).

A recording is a CSV, a row a pose:
  tendon displacements  one column a tendon, in mm, positive pulled (--pull-sign -1 for the
                        other way), named after its servo (`servo_<id>_mm`, the ids of the
                        robot file's [devices.actuator] ids, a list a section, base first) or
                        its place (`s<k>_t<j>_mm`, 1-based)
  tip_x, tip_y, tip_z   the tip in the tracker's frame, in mm (the base pose is fitted)
  pattern_label         optional: the report's errors by label

A simulated experiment's folder (or its run.mcap) is a recording with a known answer
(read_run): where its motors were and its true tips, every cycle.

The drawn robot's tendons at zero displacement are each section straight at its longest
(`length_max_m`: nothing pulled), or, for sections of fixed length (`extensible = false`), at
their `length_m`; the zero offsets are fitted from there (for those, each tendon's slack: positive,
a pull it takes up before it bends anything; negative, a pretension).
"""

from __future__ import annotations

import csv
import json
import math
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np

from app.config import ConfigError, load_config
from app.config.robot_model import model_from_config, robot_geometry
from app.runs.identification_plot import predicted_against_measured
from core.identification import (
    Kinematics,
    error_figures,
    fit,
    predict_tips,
    repeatability_floor_m,
    repeated_pairs,
)
from core.pcc import bend_from_arc

TIP_COLUMNS = ("tip_x", "tip_y", "tip_z")


@dataclass
class Recording:
    """displacements_m (R, N, T) pulled positive; tips_m (R, 3); labels (R,) or None."""
    displacements_m: np.ndarray
    tips_m: np.ndarray
    labels: list[str] | None


def tendon_columns(cfg, header: list[str]) -> list[list[str]]:
    """The column of each tendon (N lists of T names): by servo id where the file names them
    so, else by place."""
    n, t = cfg.robot.sections, cfg.robot.value(0, "tendons")
    by_place = [[f"s{k + 1}_t{j + 1}_mm" for j in range(t)] for k in range(n)]
    ids = cfg.devices.actuator.ids
    by_servo = None if ids is None else [[f"servo_{i}_mm" for i in row] for row in ids]
    for names in (by_servo, by_place):
        if names is not None and all(c in header for row in names for c in row):
            return names
    wanted = " or ".join(", ".join(c for row in names for c in row)
                         for names in (by_servo, by_place) if names is not None)
    raise ConfigError(f"the recording has no column for every tendon: wanted {wanted}")


def read_recording(paths: list[Path], cfg, pull_sign: float, tips: bool = True) -> Recording:
    """The rows of every CSV (or simulated run: read_run) in paths, in order. tips: the tip
    columns are required."""
    parts = []
    for path in paths:
        if not Path(path).exists():
            raise ConfigError(f"{path}: no such file or folder")
        is_run = Path(path).is_dir() or Path(path).suffix == ".mcap"
        parts.append(read_run(path, cfg) if is_run else
                     _read_csv(Path(path), cfg, pull_sign, tips))
    displacements = np.concatenate([p.displacements_m for p in parts])
    if not len(displacements):
        raise ConfigError("the recording has no rows")
    labels = [lab for p in parts for lab in (p.labels or [None] * len(p.tips_m))]
    return Recording(displacements, np.concatenate([p.tips_m for p in parts]),
                     labels if any(labels) else None)


def _read_csv(path: Path, cfg, pull_sign: float, tips: bool) -> Recording:
    """A tracker's CSV: displacements in m, pulled positive (pull_sign), tips in m."""
    rows = []
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        header = reader.fieldnames or []
        names = tendon_columns(cfg, header)
        if tips and not all(c in header for c in TIP_COLUMNS):
            raise ConfigError(f"{path}: no tip_x, tip_y, tip_z columns (mm)")
        for line, row in enumerate(reader, start=2):
            try:
                d = [[float(row[c]) for c in r] for r in names]
                tip = [float(row[c]) for c in TIP_COLUMNS] if tips else [0.0] * 3
            except (TypeError, ValueError) as exc:
                raise ConfigError(f"{path}:{line}: not a number ({exc})") from exc
            if not all(math.isfinite(v) for v in (*np.ravel(d), *tip)):
                raise ConfigError(f"{path}:{line}: a value that is not finite")
            rows.append((d, tip, row.get("pattern_label")))
    n, t = cfg.robot.sections, cfg.robot.value(0, "tendons")
    return Recording(pull_sign * np.reshape([r[0] for r in rows], (-1, n, t)) * 1e-3,
                     np.reshape([r[1] for r in rows], (-1, 3)) * 1e-3, [r[2] for r in rows])


def read_run(path: Path, cfg) -> Recording:
    """A simulated run (an experiment; the twin's too) as a recording with a known answer: a
    row a cycle, where the simulated robot's motors were (/servo's true_motor_m: what its
    servos would report) as displacements from lengths_at_zero_m, and its true tip
    (/robot/shape's truth, the base frame) as the tracked one."""
    from app.runs.recorded_run import RecordedRun, run_mcap_of

    mcap = run_mcap_of(path)
    zero = lengths_at_zero_m(model_from_config(cfg), cfg.robot.inextensible_lengths_m())
    displacements, tips = [], []
    with RecordedRun(mcap) as run:
        for k, msg in enumerate(run.servo):
            motors = msg.get("true_motor_m")
            truth = None if motors is None else run.cycle(k).shapes.get("truth")
            if truth is None:
                continue
            motors = np.asarray(motors, float)
            if motors.shape == zero.shape and np.all(np.isfinite(motors)):
                displacements.append(zero - motors)
                tips.append(np.asarray(truth[0], float)[-1])
    if not tips:
        raise ConfigError(f"{mcap}: no simulated robot's motors and true tip (an experiment "
                          "in simulation records them; a real robot's come from a CSV)")
    return Recording(np.array(displacements), np.array(tips), None)


def lengths_at_zero_m(model, section_lengths_m=None) -> np.ndarray:
    """(N, T) the drawn tendons' lengths with every section straight at its longest, or at
    section_lengths_m (N,) (sections of fixed length)."""
    lengths = model.length_max_m if section_lengths_m is None else section_lengths_m
    straight = bend_from_arc(np.asarray(lengths, float), 0.0, 0.0)
    return model.tendons.paths().lengths(straight).reshape(model.sections, -1)


def identify(cfg_path: Path, data: list[Path], out: Path, holdout: float = 0.2,
             val: list[Path] | None = None, pull_sign: float = 1.0, seed: int = 0,
             noise_m: float = 0.0005, fit_marker_offset: bool = False,
             repeat_tolerance_m: float = 1e-5) -> dict:
    """Fit, write out (the fitted robot file), out's .report.json and .png (the predicted
    against the measured tips); returns the report.
    fit_marker_offset: the tracked point is off the tip (a marker on a stand-off): fitted;
    repeat_tolerance_m: rows whose displacements agree within it repeat a command (the
    repeatability floor's)."""
    cfg = load_config(cfg_path)
    model = robot_geometry(cfg.robot)
    fixed = cfg.robot.inextensible_lengths_m()
    rec = read_recording(data, cfg, pull_sign)
    if val:
        train, test = rec, read_recording(val, cfg, pull_sign)
    else:
        if not 0.0 <= holdout < 1.0:
            raise ConfigError("--holdout: must be in [0, 1)")
        order = np.random.default_rng(seed).permutation(len(rec.tips_m))
        cut = len(order) - int(round(holdout * len(order)))
        train, test = _rows(rec, order[:cut]), _rows(rec, order[cut:]) if cut < len(order) \
            else None
    zero = lengths_at_zero_m(model, fixed)
    paths = model.tendons.paths()        # core.identification's own statics and zero offsets
    try:
        result = fit(paths, zero, train.displacements_m, train.tips_m, noise_m,
                     fit_marker_offset, fixed)
    except ValueError as exc:
        raise ConfigError(f"identify: {exc}") from exc
    kin = result.kinematics
    length = float(np.sum(model.length_max_m if fixed is None else fixed))
    report = {"train": error_figures(result.residuals_m, length), "rows": len(train.tips_m)}
    held = None
    if test is not None and len(test.tips_m):
        held = (test.tips_m, predict_tips(kin, paths, zero, test.displacements_m,
                                          fixed))
        errors = np.linalg.norm(held[1] - held[0], axis=1)
        report["holdout"] = error_figures(errors, length)
        report["holdout_rows"] = len(test.tips_m)
        report["by_label"] = _by_label(test, errors, length)
    floor = repeatability_floor_m(rec.displacements_m, rec.tips_m, repeat_tolerance_m)
    report["floor_mm"] = None if floor is None else floor * 1e3
    report["floor_pairs"] = len(repeated_pairs(rec.displacements_m, repeat_tolerance_m))
    report["floor_tolerance_mm"] = repeat_tolerance_m * 1e3
    report["parameters"] = _parameters(kin, result.standard_errors, model, zero, fixed)
    # What the recording leaves free: a common slack of a section whose tendons were all taut in
    # every row (a common pull is then a pretension, which bends nothing), for one.
    report["undetermined"] = [list(c) for c in result.undetermined]
    _write_fitted(cfg_path, model, out, kin, zero, pull_sign, report, fixed)
    Path(f"{out}.report.json").write_text(json.dumps(report, indent=2) + "\n")
    figure = predicted_against_measured(
        (train.tips_m, predict_tips(kin, paths, zero, train.displacements_m,
                                    fixed)),
        held,
        f"identify: tip rms {report['train']['rms_mm']:.2f} mm training (grey)"
        + ("" if held is None else f", {report['holdout']['rms_mm']:.2f} mm held out (blue)"))
    cv2.imwrite(f"{out}.png", figure)
    return report


def predict(cfg_path: Path, data: list[Path], out: Path) -> int:
    """The tips that a fitted file predicts for each row's displacements, as tip_x, tip_y,
    tip_z (mm, the tracker's frame) in out. Returns the row count."""
    cfg = load_config(cfg_path)
    if cfg.identified is None:
        raise ConfigError(f"{cfg_path}: no [identified] table (write one with identify)")
    model = robot_geometry(cfg.robot)
    fixed = cfg.robot.inextensible_lengths_m()
    ident = cfg.identified
    if (fixed is None) != (ident.bending_stiffness_ratio is None):
        raise ConfigError(f"{cfg_path}: identified.bending_stiffness_ratio and "
                          "tendon_stiffness_ratio are for sections of fixed length (robot."
                          "extensible = false), and only for those")
    rec = read_recording(data, cfg, ident.pull_sign, tips=False)
    n, t = model.sections, len(ident.lengths_at_zero_m[0])
    kin = Kinematics(np.array(ident.tracker_base_rotvec, float),
                     np.array(ident.tracker_base_position_m, float), np.zeros(n), np.ones(n),
                     np.zeros((n, t)), np.array(ident.marker_offset_m, float))
    if fixed is not None:
        kin = replace(kin, log_bending_stiffness=np.log(ident.bending_stiffness_ratio),
                      log_tendon_stiffness=float(np.log(ident.tendon_stiffness_ratio)))
    tips = predict_tips(kin, model.tendons.paths(), np.array(ident.lengths_at_zero_m, float),
                        rec.displacements_m, fixed) * 1e3
    with open(out, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(TIP_COLUMNS)
        writer.writerows([[f"{v:.4f}" for v in tip] for tip in tips])
    return len(tips)


def _rows(rec: Recording, index: np.ndarray) -> Recording:
    return Recording(rec.displacements_m[index], rec.tips_m[index],
                     None if rec.labels is None else [rec.labels[i] for i in index])


def _by_label(rec: Recording, errors: np.ndarray, length: float) -> dict:
    if rec.labels is None:
        return {}
    labels = np.array(rec.labels)
    return {str(lab): error_figures(errors[labels == lab], length) for lab in sorted(set(labels))}


def _parameters(kin: Kinematics, se: Kinematics, model, zero: np.ndarray, fixed) -> dict:
    radii = np.asarray(model.tendons.radii_m)
    statics = {} if fixed is None else {
        "bending_stiffness_ratio": np.exp(kin.log_bending_stiffness).tolist(),
        # The standard error of log K is K's relative one.
        "bending_stiffness_ratio_se": (np.exp(kin.log_bending_stiffness)
                                       * se.log_bending_stiffness).tolist(),
        "tendon_stiffness_ratio": float(np.exp(kin.log_tendon_stiffness)),
        "tendon_stiffness_ratio_se": float(np.exp(kin.log_tendon_stiffness)
                                           * se.log_tendon_stiffness)}
    return {
        "sections": "extensible" if fixed is None else "inextensible",
        **statics,
        "angle_offsets_deg": np.rad2deg(kin.angle_offsets_rad).tolist(),
        "angle_offsets_se_deg": np.rad2deg(se.angle_offsets_rad).tolist(),
        "tendon_radius_m": (radii * kin.radius_gains).tolist(),
        "tendon_radius_se_m": (radii * se.radius_gains).tolist(),
        "zero_offsets_mm": (kin.zero_offsets_m * 1e3).tolist(),
        "zero_offsets_se_mm": (se.zero_offsets_m * 1e3).tolist(),
        "base_rotvec": kin.base_rotvec.tolist(), "base_position_m": kin.base_position_m.tolist(),
        "marker_offset_m": kin.marker_offset_m.tolist(),
        "marker_offset_se_m": se.marker_offset_m.tolist(),
        "lengths_at_zero_m": (zero + kin.zero_offsets_m).tolist(),
        "gauge": "the first section's angle offset is 0: the base pose holds its turn",
    }


def _write_fitted(cfg_path: Path, model, out: Path, kin: Kinematics, zero: np.ndarray,
                  pull_sign: float, report: dict, fixed) -> None:
    """The robot file (cfg_path's, of model) with the fitted radii and tendon angles per
    section, and [identified]."""
    data = tomllib.loads(Path(cfg_path).read_text())
    robot = data.setdefault("robot", {})
    sections = robot.get("section") or [{} for _ in range(model.sections)]
    for k, section in enumerate(sections):
        section["tendon_radius_m"] = round(float(model.tendons.radii_m[k]
                                                 * kin.radius_gains[k]), 6)
        angles = np.rad2deg(np.asarray(model.tendons.angles_rad[k]) + kin.angle_offsets_rad[k])
        section["tendon_angles_deg"] = [round(float(a), 4) for a in angles]
    robot.pop("tendon_angles_deg", None)
    robot["section"] = sections
    holdout = report.get("holdout")
    data["identified"] = {
        "tracker_base_position_m": [round(float(v), 6) for v in kin.base_position_m],
        "tracker_base_rotvec": [round(float(v), 8) for v in kin.base_rotvec],
        "lengths_at_zero_m": [[round(float(v), 6) for v in row]
                              for row in zero + kin.zero_offsets_m],
        "marker_offset_m": [round(float(v), 6) for v in kin.marker_offset_m],
        **({} if fixed is None else {
            "bending_stiffness_ratio": [round(float(v), 6)
                                        for v in np.exp(kin.log_bending_stiffness)],
            "tendon_stiffness_ratio": round(float(np.exp(kin.log_tendon_stiffness)), 6)}),
        "pull_sign": float(pull_sign), "train_rms_mm": round(report["train"]["rms_mm"], 4),
        **({} if holdout is None else {"holdout_rms_mm": round(holdout["rms_mm"], 4)}),
        **({} if report["floor_mm"] is None else {"floor_mm": round(report["floor_mm"], 4)}),
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(f"# Fitted by `python -m app identify` from {cfg_path.name}: the tendon radii "
                   "and angles of each section,\n# the base pose in the tracker's frame and the "
                   "tendons' lengths at zero displacement.\n" + to_toml(data))
    load_config(out)              # it loads as any robot file, or this is a bug


def to_toml(data: dict, prefix: str = "") -> str:
    """A TOML text of data (tables, arrays of tables, scalars, lists). Written here: the
    standard library reads TOML but does not write it, and the files are small and plain."""
    lines, tables = [], []
    for key, value in data.items():
        if isinstance(value, dict):
            tables.append((key, value, False))
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            tables.append((key, value, True))
        else:
            lines.append(f"{key} = {_value(value)}")
    out = "\n".join(lines) + ("\n" if lines else "")
    for key, value, many in tables:
        name = f"{prefix}{key}"
        for table in (value if many else [value]):
            out += f"\n{'[[' if many else '['}{name}{']]' if many else ']'}\n"
            out += to_toml(table, f"{name}.")
    return out


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")
