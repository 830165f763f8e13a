"""`python -m app compare --out DIR`: every servo law on the same references, on the ideal
profile (the PCC plant: the controller's model with a tendon radius error and a lag) and on the
realistic one (the Cosserat plant with gravity, friction, backlash, a late, jittery, lossy camera
a little off its calibration, and occluded markers), for 2 and 3 sections.

The references (--references per robot, 20 by default) are drawn once per robot by the sampler
of the realistic robot, which knows what its tendons can hold, so they are the same for every
law and both plants. Each run starts retracted and lasts --duration-s. Writes DIR/table.md
(printed too), DIR/summary.json, DIR/comparison.png and one folder per run under DIR/runs.
Runs go through app.runs.sweep (local processes or Ray; --resume skips the runs done).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import cv2
import numpy as np

from app.config import ReferenceConfig, apply_camera_calibration, load_config, validate
from app.config.robot_model import model_from_config
from app.runs.paper_protocol import (
    PAPER_TABLE1,
    PAPER_TABLE2,
    PROFILES,
    SCENARIOS,
    calibrate_profile,
    protocol_run,
)
from app.runs.plot import _nice_ticks
from app.runs.run_mcap import mcap_available
from core.reference_sampler import ReferenceSpace, sample_reference
from core.servo.laws import LAWS

__all__ = ["LAWS", "PROFILES", "main"]
FIGURES = ("task_px", "task_mm", "config_px", "config_mm")


def references(sections: int, count: int, seed: int = 0) -> list[np.ndarray]:
    """count tendon-length references (N, 3) the realistic robot's tendons can hold."""
    base = load_config(SCENARIOS / PROFILES["realistic"][sections])
    space = ReferenceSpace(model_from_config(base))
    rng = np.random.default_rng(5000 + 100 * sections + seed)
    return [sample_reference(rng, space)[0] for _ in range(count)]


def run_config(profile: str, sections: int, law: str, lengths: np.ndarray, index: int,
               duration_s: float, calibration: str | None = None):
    """calibration: a camera calibration file to servo with (None: the configured camera)."""
    base = load_config(SCENARIOS / PROFILES[profile][sections])
    if calibration:
        base = apply_camera_calibration(base, Path(calibration))
    cfg = dataclasses.replace(
        base, reference=ReferenceConfig(tendon_lengths_m=np.asarray(lengths).tolist()),
        controller=dataclasses.replace(base.controller, law=law),
        run=dataclasses.replace(base.run, duration_s=duration_s),
        sim=dataclasses.replace(base.sim, seed=index))
    return validate(cfg, need_reference=True)


def run_one(params: dict, folder: Path) -> dict:
    """One run of the comparison (app.runs.sweep's run_one): its metrics, with where it came
    from. params: profile, sections, law, index, lengths (N x 3 list), duration_s, record."""
    p = params
    cfg = run_config(p["profile"], p["sections"], p["law"], p["lengths"], p["index"],
                     p["duration_s"], p.get("calibration"))
    metrics = protocol_run(cfg, folder, f"{p['profile']}, {p['sections']} sections, "
                                        f"{p['law']}, reference {p['index']}", p["record"])
    # metrics.json has the fault of a run that ended in one (as rows_from_runs reads it).
    return {"profile": p["profile"], "sections": p["sections"], "law": p["law"],
            "index": p["index"], "metrics": metrics, "fault": metrics.get("fault")}


def sweep_specs(count: int, duration_s: float, laws, profiles, sections, record: bool,
                calibrations: dict | None = None):
    """The comparison's runs (app.runs.sweep.RunSpec), robot by robot, profile, law, reference;
    calibrations: {sections: camera calibration file} the realistic profile's runs use."""
    from app.runs.sweep import RunSpec

    specs = []
    for n in sections:
        refs = references(n, count)
        for profile in profiles:
            calibration = (calibrations or {}).get(n) if profile == "realistic" else None
            for law in laws:
                specs += [RunSpec(
                    {"profile": profile, "sections": n, "law": law, "index": i,
                     "lengths": np.asarray(refs[i]).tolist(), "duration_s": duration_s,
                     "record": record,
                     "calibration": None if calibration is None else str(calibration)},
                    f"runs/{profile}_{n}_sections/{law}/ref_{i:02d}",
                    f"{profile} {n} sections {law} ref {i}") for i in range(count)]
    return specs


def _mean_std(values) -> list[float] | None:
    v = np.array([np.nan if x is None else x for x in values], float)
    if v.size == 0 or np.all(np.isnan(v)):
        return None
    return [float(np.nanmean(v)), float(np.nanstd(v))]


def summarize(rows: list[dict], failed: list[dict] = ()) -> dict:
    """Per profile, robot and law: how many converged (the paper's criterion: the whole
    shape's error within 10 % of its start), how many ended in a fault, and the means (+- std)
    over the runs that did not fault (a fault's last seconds are not a steady state) of the
    steady state, settling, and the true tip and whole-shape error. failed: the runs that
    raised ({profile, sections, law, index, error}), counted apart with their reasons."""
    out: dict = {}
    for row in rows:
        key = (row["profile"], row["sections"], row["law"])
        out.setdefault(key, []).append(row)
    errors: dict = {}
    for row in failed:
        key = (row["profile"], row["sections"], row["law"])
        out.setdefault(key, [])
        errors.setdefault(key, []).append(f"ref {row['index']}: {row['error']}")
    summary = {}
    for (profile, sections, law), group in sorted(out.items()):
        ok = [r["metrics"] for r in group if not r["fault"]]
        entry = {
            "runs": len(group), "converged": sum(r["metrics"]["converged"] for r in group),
            "faulted": sum(bool(r["fault"]) for r in group),
            "faults": sorted({r["fault"].split(":")[0] for r in group if r["fault"]}),
            **{k: _mean_std([m["steady_state"][k] for m in ok]) for k in FIGURES},
            "settling_s": {c: _mean_std([m["settling_time_s"][c] for m in ok])
                           for c in ("stringent", "relaxed")},
            "true_tip_mm": _mean_std([m["truth"]["tip_error_mm"] for m in ok]),
            "true_shape_mm": _mean_std([m["truth"]["shape_error_mm"] for m in ok]),
        }
        if (profile, sections, law) in errors:
            entry["failed"] = len(errors[profile, sections, law])
            entry["failures"] = errors[profile, sections, law]
        summary.setdefault(profile, {}).setdefault(f"{sections}_sections", {})[law] = entry
    return summary


def _cell(ms, digits=2) -> str:
    return "-" if ms is None else f"{ms[0]:.{digits}f} ± {ms[1]:.{digits}f}"


def table_markdown(summary: dict) -> str:
    lines = ["| profile | sections | law | converged | faults | task px | task mm | config px | "
             "config mm | settling s (5 % / 10 %) | true tip mm | true shape mm |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for sections in (2, 3):
        p1 = PAPER_TABLE1[sections]
        p2 = PAPER_TABLE2["2 (stringent)" if sections == 2 else "3"]
        lines.append(f"| paper (hardware) | {sections} | paper | 6/6 | - | "
                     f"{_cell(p1['task_px'], 1)}"
                     f" | {_cell(p1['task_mm'], 1)} | {_cell(p1['config_px'], 1)} | "
                     f"{_cell(p1['config_mm'], 1)} | {_cell(p2['settle'], 1)} | - | - |")
    for profile, robots in summary.items():
        for robot, laws in robots.items():
            for law, e in laws.items():
                settle = " / ".join(_cell(e["settling_s"][c], 1) for c in ("stringent", "relaxed"))
                lines.append(
                    f"| {profile} | {robot.split('_')[0]} | {law} | {e['converged']}/{e['runs']} "
                    f"| {e['faulted']}{failed_cell(e)} | {_cell(e['task_px'])} | "
                    f"{_cell(e['task_mm'])} | "
                    f"{_cell(e['config_px'])} "
                    f"| {_cell(e['config_mm'])} | {settle} | {_cell(e['true_tip_mm'])} | "
                    f"{_cell(e['true_shape_mm'])} |")
    failures = [f"- {profile}, {robot.split('_')[0]} sections, {law}, {line}"
                for profile, robots in summary.items() for robot, laws in robots.items()
                for law, e in laws.items() for line in e.get("failures", [])]
    if failures:
        lines += ["", "Runs that failed (they raised; not in the figures above):", *failures]
    return "\n".join(lines) + "\n"


def failed_cell(entry: dict) -> str:
    return f" (+{entry['failed']} failed)" if entry.get("failed") else ""


def comparison_figure(summary: dict) -> np.ndarray:
    """Bars of the configuration-space error (px, the runs without a fault) per law, one panel
    per profile and robot, the paper's hardware figure dashed, the convergence above each bar."""
    panels = [(p, r) for p in summary for r in summary[p]]
    w, h = 560, 360
    fig = np.full((h * ((len(panels) + 1) // 2), 2 * w, 3), 255, np.uint8)
    colors = [(180, 110, 40), (60, 160, 230), (80, 170, 90), (150, 80, 170)]
    for i, (profile, robot) in enumerate(panels):
        ox, oy = (i % 2) * w, (i // 2) * h
        laws = summary[profile][robot]
        sections = int(robot.split("_")[0])
        paper = PAPER_TABLE1[sections]["config_px"][0]
        values = [(e["config_px"] or [np.nan])[0] for e in laws.values()]
        top = max([paper * 1.3] + [v * 1.15 for v in values if np.isfinite(v)])
        x0, y0, y1 = ox + 70, oy + 50, oy + h - 50
        cv2.putText(fig, f"{profile}, {sections} sections: configuration error (px)",
                    (ox + 20, oy + 28), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
        cv2.line(fig, (x0, y0), (x0, y1), (0, 0, 0), 1)
        cv2.line(fig, (x0, y1), (ox + w - 20, y1), (0, 0, 0), 1)
        for tick in _nice_ticks(0.0, top):
            y = int(y1 - tick / top * (y1 - y0))
            cv2.putText(fig, f"{tick:g}", (ox + 20, y + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                        (80, 80, 80), 1, cv2.LINE_AA)
        y_paper = int(y1 - paper / top * (y1 - y0))
        for xd in range(x0, ox + w - 20, 12):
            cv2.line(fig, (xd, y_paper), (xd + 6, y_paper), (0, 0, 200), 1)
        cv2.putText(fig, "paper (hardware)", (ox + w - 160, y_paper - 6),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 200), 1, cv2.LINE_AA)
        bar = (w - 120) // max(len(laws), 1)
        for j, ((law, e), v) in enumerate(zip(laws.items(), values, strict=True)):
            bx = x0 + 15 + j * bar
            if np.isfinite(v):
                yb = int(y1 - min(v, top) / top * (y1 - y0))
                cv2.rectangle(fig, (bx, yb), (bx + bar - 20, y1), colors[j % 4], -1)
            else:
                yb = y1
            cv2.putText(fig, f"{e['converged']}/{e['runs']}", (bx, yb - 6),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
            cv2.putText(fig, law, (bx, y1 + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (0, 0, 0), 1,
                        cv2.LINE_AA)
    return fig


def rows_from_runs(out_dir: Path) -> list[dict]:
    """The rows of a comparison already run, from its run folders' metrics.json."""
    rows = []
    for path in sorted((out_dir / "runs").glob("*_sections/*/ref_*/metrics.json")):
        profile, n = path.parts[-4].rsplit("_", 2)[0], int(path.parts[-4].split("_")[-2])
        metrics = json.loads(path.read_text())
        rows.append({"profile": profile, "sections": n, "law": path.parts[-3],
                     "index": int(path.parts[-2].split("_")[1]), "metrics": metrics,
                     "fault": metrics.get("fault")})
    return rows


def write_summary(out_dir: Path, rows: list[dict], failed: list[dict] = ()) -> None:
    summary = summarize(rows, failed)
    out_dir.mkdir(parents=True, exist_ok=True)
    table = table_markdown(summary)
    (out_dir / "table.md").write_text(table)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    cv2.imwrite(str(out_dir / "comparison.png"), comparison_figure(summary))
    print("\n" + table + f"wrote {out_dir / 'table.md'}, summary.json, comparison.png")


def main(out_dir: Path, count: int = 20, duration_s: float = 20.0, options=None,
         laws=LAWS, profiles=tuple(PROFILES), sections=(2, 3), from_runs: bool = False,
         record: bool = True) -> int:
    """options: app.runs.sweep.SweepOptions (the backend, --jobs, --resume); record: each
    run's run.mcap in its folder (where foxglove-sdk is installed). Exit status: 1 when a run
    failed (it raised), 130 when interrupted (the table is written from the finished runs)."""
    from app.runs.sweep import SweepOptions, run_sweep

    record = record and mcap_available() is None
    if from_runs:
        rows = rows_from_runs(out_dir)
        if not rows:
            raise FileNotFoundError(f"no runs under {out_dir / 'runs'}")
        write_summary(out_dir, rows)
        return 0
    # The lab's protocol: the realistic camera is not where its configuration says, so it is
    # calibrated first (app.runs.paper_protocol.calibrate_profile), and its runs use that.
    calibrations = (calibrate_profile("realistic", out_dir, sections)
                    if "realistic" in profiles else {})
    specs = sweep_specs(count, duration_s, laws, profiles, sections, record, calibrations)
    sweep = run_sweep(specs, run_one, out_dir, options or SweepOptions(), title="compare")
    failed = [{**o.spec.params, "error": o.error} for o in sweep.failed]
    if sweep.results or failed:
        write_summary(out_dir, sweep.results, failed)
    return sweep.exit_status
