"""The paper's evaluation protocol in simulation: 6 random references for 2 sections and 6 for 3,
each starting fully retracted, with the default mismatch and noise; prints the paper's Table 1
(steady-state errors) and Table 2 (transient response) beside ours.

`python -m app paper --out DIR [--profile ideal|realistic]` (`make bench-paper` runs both).
Writes DIR/summary.json and one experiment folder per run. On the realistic profile, whose
camera is not where its configuration says, the lab's protocol: `calibrate camera` first on
each robot (DIR/calibration/), every reference then run with the calibration and without it,
Tables 1 and 2 from the calibrated runs, Table 3 the true errors before and after.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from app.config import Config, ReferenceConfig, load_config, validate
from app.config.robot_model import model_from_config
from app.runs.experiment import run_experiment
from app.runs.results import write_outputs
from app.runs.run_mcap import mcap_available
from core.reference_sampler import ReferenceSpace, sample_reference

SCENARIOS = Path(__file__).resolve().parents[2] / "static" / "scenarios"
# The shipped robots and cameras: "ideal" on the PCC plant, "realistic" on the Cosserat plant
# with what a lab's hardware adds (static/scenarios/realistic_*.toml).
PROFILES = {
    "ideal": {2: "two_sections.toml", 3: "three_sections.toml"},
    "realistic": {2: "realistic_two_sections.toml", 3: "realistic_three_sections.toml"},
}

# The paper's hardware figures (mean, std): Table 1 (px / mm) and Table 2 (s).
PAPER_TABLE1 = {
    2: {"task_px": (9.5, 4.7), "task_mm": (3.6, 1.2), "config_px": (10.2, 4.9),
        "config_mm": (3.7, 1.2)},
    3: {"task_px": (14.3, 6.9), "task_mm": (6.7, 4.5), "config_px": (16.8, 8.6),
        "config_mm": (7.5, 5.5)},
}
PAPER_TABLE2 = {
    "2 (stringent)": {"rise": (4.8, 1.9), "settle": (12.5, 1.1)},
    "2 (relaxed)": {"rise": (1.9, 0.9), "settle": (5.1, 2.1)},
    "3": {"rise": (2.75, 1.6), "settle": (8.2, 3.1)},
}


def reference_space(cfg) -> ReferenceSpace:
    return ReferenceSpace(model_from_config(cfg))


def protocol_configs(sections: int, trials: int, seed0: int = 0, profile: str = "ideal"):
    """The scenario for each trial: the shipped robot/camera of that size, a random reference."""
    base = load_config(SCENARIOS / PROFILES[profile][sections])
    space = reference_space(base)
    rng = np.random.default_rng(1000 * sections + seed0)
    out = []
    for i in range(trials):
        lengths, _ = sample_reference(rng, space)
        out.append(protocol_config(base, lengths.tolist(), seed0 + i))
    return out


def protocol_config(base, lengths: list, seed: int):
    """base (the profile's scenario) with a reference (N x 3 tendon lengths) and a seed."""
    cfg = dataclasses.replace(base, reference=ReferenceConfig(tendon_lengths_m=lengths),
                              sim=dataclasses.replace(base.sim, seed=seed))
    return validate(cfg, need_reference=True)


def _mean_std(values) -> tuple[float, float]:
    v = np.array([np.nan if x is None else x for x in values], float)
    return float(np.nanmean(v)), float(np.nanstd(v))


def _seconds(t) -> str:
    return "not reached" if t is None else f"{t:.1f} s"


def _fmt(ms) -> str:
    return f"{ms[0]:5.2f} +- {ms[1]:4.2f}"


def protocol_run(cfg: Config, folder: Path, label: str, record: bool) -> dict:
    """One run of the protocol (or of compare) into folder (log.csv, plot.png, metrics.json,
    config.json and, with record, run.mcap, without depth); returns its metrics (with "fault"
    when it ended in one)."""
    # A sweep's run.mcap leaves the depth out: at 2 Hz it is four fifths of the file.
    cfg = dataclasses.replace(cfg, record=dataclasses.replace(cfg.record, depth_hz=0.0))
    folder.mkdir(parents=True, exist_ok=True)
    result = run_experiment(cfg, mcap_path=folder / "run.mcap" if record else None)
    write_outputs(cfg, result, folder, label)
    return result.metrics


def sweep_specs(trials: int, profile: str, record: bool, calibrations: dict | None = None
                ) -> list:
    """The protocol's runs (app.runs.sweep.RunSpec): trials references for 2, then 3 sections.
    calibrations: {sections: camera calibration file}; each reference then runs with it and,
    as before, without it (its folder and label end in "uncalibrated")."""
    from app.runs.sweep import RunSpec

    specs = []
    for sections in (2, 3):
        calibration = (calibrations or {}).get(sections)
        for i, cfg in enumerate(protocol_configs(sections, trials, profile=profile)):
            params = {"profile": profile, "sections": sections, "index": i,
                      "lengths": cfg.reference.tendon_lengths_m, "seed": cfg.sim.seed,
                      "record": record, "calibration": None}
            label = f"{sections} sections, reference {i}"
            if calibration is not None:
                specs.append(RunSpec({**params, "calibration": str(calibration)},
                                     f"{sections}_sections_{i}", label))
                specs.append(RunSpec(params, f"{sections}_sections_{i}_uncalibrated",
                                     f"{label}, uncalibrated"))
            else:
                specs.append(RunSpec(params, f"{sections}_sections_{i}", label))
    return specs


def run_one(params: dict, folder: Path) -> dict:
    """One run of the protocol (app.runs.sweep's run_one): its metrics."""
    from app.config import apply_camera_calibration

    base = load_config(SCENARIOS / PROFILES[params["profile"]][params["sections"]])
    if params.get("calibration"):
        base = apply_camera_calibration(base, Path(params["calibration"]))
    cfg = protocol_config(base, params["lengths"], params["seed"])
    return protocol_run(cfg, folder, f"{params['sections']} sections, reference "
                                     f"{params['index']}", params["record"])


def calibrate_profile(profile: str, out_dir: Path, sections=(2, 3), progress=print) -> dict:
    """The lab's first step on a profile whose camera is not where its configuration says
    (the realistic one): `calibrate camera` on each robot, into out_dir/calibration/
    {2,3}_sections/camera_cal.toml (its run.mcap beside it). Returns {sections: file} of the
    fits that were not refused."""
    from app.runs.camera_calibration_run import calibrate_first

    files = {}
    for n in sections:
        progress(f"calibrate camera, {n} sections:")
        found = calibrate_first(load_config(SCENARIOS / PROFILES[profile][n]),
                                out_dir / "calibration" / f"{n}_sections" / "camera_cal.toml",
                                progress=lambda text: progress(f"  {text}"))
        if found is None:
            progress(f"  {n} sections: the calibration was refused; its runs go uncalibrated")
        else:
            files[n] = found
    return files


def main(out_dir: Path, trials: int = 6, profile: str = "ideal", record: bool = True,
         options=None) -> int:
    """record: each run's run.mcap in its folder (where foxglove-sdk is installed); options:
    app.runs.sweep.SweepOptions (the backend, --jobs, --resume). Exit status: 0 when every run
    converged, 1 when one did not or failed (raised), 130 interrupted (nothing written)."""
    from app.runs.sweep import SweepOptions, run_sweep

    record = record and mcap_available() is None
    print(f"profile: {profile} ({', '.join(PROFILES[profile].values())})")
    calibrations = calibrate_profile(profile, out_dir) if profile == "realistic" else {}
    specs = sweep_specs(trials, profile, record, calibrations)
    sweep = run_sweep(specs, run_one, out_dir, options or SweepOptions(), title="paper")
    if sweep.interrupted:
        return sweep.exit_status
    runs: dict = {2: [], 3: []}
    uncalibrated: dict = {2: [], 3: []}
    for outcome in sweep.outcomes:
        if not outcome.ok:
            print(f"  {outcome.spec.label}: FAILED: {outcome.error}")
            continue
        m = outcome.result
        p = outcome.spec.params
        before = p["sections"] in calibrations and not p.get("calibration")
        (uncalibrated if before else runs)[p["sections"]].append(m)
        print(f"  {outcome.spec.label}: converged={m['converged']} "
              f"task {m['steady_state']['task_px']:.2f} px / "
              f"{m['steady_state']['task_mm']:.2f} mm, settling (5 %) "
              f"{_seconds(m['settling_time_s']['stringent'])}", flush=True)
    if not all(runs.values()):
        print("paper: no table: a section count has no run that finished")
        return 1

    summary = {}
    print("\nTable 1: steady-state error (px / mm), mean +- std over the references")
    print(f"{'sections':>9} | {'task space (paper)':>30} | {'task space (ours)':>30} | "
          f"{'config space (paper)':>30} | {'config space (ours)':>30}")
    for sections, metrics in runs.items():
        ours = {k: _mean_std([m["steady_state"][k] for m in metrics])
                for k in ("task_px", "task_mm", "config_px", "config_mm")}
        paper = PAPER_TABLE1[sections]
        summary[f"{sections}_sections"] = {
            "steady_state": ours,
            "converged": sum(m["converged"] for m in metrics), "trials": len(metrics),
            "rise_time_s": {c: _mean_std([m["rise_time_s"][c] for m in metrics])
                            for c in ("stringent", "relaxed")},
            "settling_time_s": {c: _mean_std([m["settling_time_s"][c] for m in metrics])
                                for c in ("stringent", "relaxed")},
            "truth_tip_error_mm": _mean_std([m["truth"]["tip_error_mm"] for m in metrics]),
        }
        print(f"{sections:>9} | {_fmt(paper['task_px'])} / {_fmt(paper['task_mm'])} | "
              f"{_fmt(ours['task_px'])} / {_fmt(ours['task_mm'])} | "
              f"{_fmt(paper['config_px'])} / {_fmt(paper['config_mm'])} | "
              f"{_fmt(ours['config_px'])} / {_fmt(ours['config_mm'])}")

    print("\nTable 2: transient response (s), mean +- std")
    print(f"{'sections':>14} | {'rise (paper)':>14} | {'rise (ours)':>14} | "
          f"{'settling (paper)':>16} | {'settling (ours)':>16}")
    rows = {"2 (stringent)": (2, "stringent"), "2 (relaxed)": (2, "relaxed"),
            "3": (3, "relaxed")}
    for label, (sections, crit) in rows.items():
        s = summary[f"{sections}_sections"]
        p = PAPER_TABLE2[label]
        print(f"{label:>14} | {_fmt(p['rise']):>14} | {_fmt(s['rise_time_s'][crit]):>14} | "
              f"{_fmt(p['settle']):>16} | {_fmt(s['settling_time_s'][crit]):>16}")
    s3 = summary["3_sections"]
    print(f"{'3 (stringent)':>14} | {'-':>14} | {_fmt(s3['rise_time_s']['stringent']):>14} | "
          f"{'-':>16} | {_fmt(s3['settling_time_s']['stringent']):>16}")
    for sections in (2, 3):
        s = summary[f"{sections}_sections"]
        print(f"\n{sections} sections: {s['converged']}/{s['trials']} converged; "
              f"true end-effector error {_fmt(s['truth_tip_error_mm'])} mm")
    if calibrations:
        print("\nTable 3: true errors (mm, mean +- std), the camera calibrated first "
              "(`calibrate camera`) and not")
        print(f"{'sections':>9} | {'end effector, before':>22} | {'after':>15} | "
              f"{'shape, before':>15} | {'after':>15}")
        for sections, metrics in runs.items():
            if not uncalibrated[sections]:
                continue
            s = summary[f"{sections}_sections"]
            s["truth_shape_error_mm"] = _mean_std([m["truth"]["shape_error_mm"]
                                                   for m in metrics])
            s["uncalibrated"] = {
                "converged": sum(m["converged"] for m in uncalibrated[sections]),
                "truth_tip_error_mm": _mean_std([m["truth"]["tip_error_mm"]
                                                 for m in uncalibrated[sections]]),
                "truth_shape_error_mm": _mean_std([m["truth"]["shape_error_mm"]
                                                   for m in uncalibrated[sections]])}
            b = s["uncalibrated"]
            print(f"{sections:>9} | {_fmt(b['truth_tip_error_mm']):>22} | "
                  f"{_fmt(s['truth_tip_error_mm']):>15} | "
                  f"{_fmt(b['truth_shape_error_mm']):>15} | "
                  f"{_fmt(s['truth_shape_error_mm']):>15}")
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    ok = all(summary[f"{n}_sections"]["converged"] == trials for n in (2, 3))
    return 0 if ok and not sweep.failed else 1
