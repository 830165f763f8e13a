"""Benchmark: the servo loop tracking markers, markerless, and hybrid, on the same sampled
references (issue 22's accuracy table and its "converges on at least 95 % (PCC) / 90 %
(realistic Cosserat) of the sampled references, with a true tip error within 2 mm of the
marker-based runs").

Modes: "markers" (the shipped scenario: ArUco markers on every tip, tracked in windows);
"markerless" (`[camera] tracking = "markerless"`, `[sim] draw_markers = false`: the body alone,
its arcs fitted to the depth); "hybrid" (markers drawn and tracking = "markerless": a marker
seen anchors its tip). Profiles: "ideal", the paper protocol's robots (static/scenarios/
{two,three}_sections.toml) on the PCC plant; "realistic", realistic_*.toml on the Cosserat
plant under gravity with friction, backlash and a late, miscalibrated camera, calibrated first
as a lab does (`calibrate camera` needs markers: they are stuck on for it, then the markerless
runs use its file too). The references are the paper protocol's (app.runs.paper_protocol), a run
a process (app.runs.sweep), through rendered images.

Prints, per profile, size and mode: convergence, the true tip error and the state estimate's
true backbone error (mm and % of the robot's length), the steady state, the tracking's own time
a frame (p50 / worst run's p99) and the cycle's p99; keeps them in tests/benchmarks/results/
markerless_loop_PROFILE.json (the README's table: `make readme`).
Run: `make bench` (or `python tests/benchmarks/bench_markerless_loop.py [--profile P]
[--references N] [--duration-s S]`).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from app.config import apply_camera_calibration, load_config  # noqa: E402
from app.runs.camera_calibration_run import calibrate_first  # noqa: E402
from app.runs.paper_protocol import PROFILES, SCENARIOS, protocol_configs, protocol_run  # noqa: E402
from app.runs.sweep import RunSpec, SweepOptions, run_sweep  # noqa: E402
from tests.benchmarks.machine_unit import BareDetection  # noqa: E402
from tests.benchmarks.result_files import result_header, write_result  # noqa: E402

MODES = ("markers", "markerless", "hybrid")


def with_mode(cfg, mode: str):
    """The scenario tracked in this mode."""
    if mode == "markers":
        return cfg
    cfg = dataclasses.replace(cfg, camera=dataclasses.replace(cfg.camera, tracking="markerless"))
    if mode == "markerless":
        cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, draw_markers=False))
    return cfg


def run_one(params: dict, folder: Path) -> dict:
    """One reference in one mode (app.runs.sweep's run_one): its metrics."""
    cfg = protocol_configs(params["sections"], params["index"] + 1,
                           profile=params["profile"])[params["index"]]
    cfg = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run,
                                                           duration_s=params["duration_s"]))
    if params.get("calibration"):
        cfg = apply_camera_calibration(cfg, Path(params["calibration"]))
    metrics = protocol_run(with_mode(cfg, params["mode"]), folder,
                           f"{params['mode']}, reference {params['index']}", False)
    lengths = np.asarray(cfg.reference.tendon_lengths_m, float)
    # The robot's length at the reference (the mean of each section's tendons, PCC).
    metrics["robot_length_m"] = float(np.sum(lengths.mean(axis=1)))
    return metrics


def calibrations(profile: str, folder: Path) -> dict:
    """{sections: camera calibration file} for the realistic profile (None where refused)."""
    if profile != "realistic":
        return {}
    out = {}
    for sections, name in PROFILES[profile].items():
        lines: list[str] = []
        out[sections] = calibrate_first(load_config(SCENARIOS / name),
                                        folder / f"calibration_{sections}" / "camera_cal.toml",
                                        progress=lines.append)
        fits = [line for line in lines if line.startswith(("fit", "calibration failed"))]
        print(f"  {sections} sections, calibrate camera: {fits[0] if fits else lines[-1]}")
    return out


def figures(metrics: list[dict]) -> dict:
    """One row of the table: a profile, size and mode's runs' figures."""
    converged = [m for m in metrics if m["converged"]]
    tips = [m["truth"]["tip_error_mm"] for m in converged]
    tip_percent = [m["truth"]["tip_error_mm"] / (1e3 * m["robot_length_m"]) * 100
                   for m in converged]
    backbone = np.array([m["truth"]["estimate_backbone_mm"] for m in metrics])
    percent = backbone / (1e3 * np.array([m["robot_length_m"] for m in metrics])) * 100
    detect = [m["detect_ms"] for m in metrics if m.get("detect_ms")]

    def mean(v):
        return float(np.mean(v)) if len(v) else None

    return {"runs": len(metrics), "converged": len(converged),
            "tip_mean_mm": mean(tips), "tip_max_mm": float(np.max(tips)) if tips else None,
            "tip_percent": mean(tip_percent),
            "backbone_mm": float(np.mean(backbone)), "backbone_percent": float(np.mean(percent)),
            "robot_length_mm": float(np.mean([1e3 * m["robot_length_m"] for m in metrics])),
            "task_px": mean([m["steady_state"]["task_px"] for m in converged]),
            "tracking_p50_ms": float(np.median([d["p50"] for d in detect])),
            "tracking_worst_p99_ms": float(np.max([d["p99"] for d in detect])),
            "cycle_worst_p99_ms": float(np.max([m["cycle_ms"]["p99"] for m in metrics]))}


def report(profile: str, sections: int, mode: str, f: dict) -> None:
    def num(v, fmt):
        return "-" if v is None else format(v, fmt)

    print(f"  {profile:9} {sections} sect {mode:10}: converged {f['converged']:2}/{f['runs']}"
          f" ({100 * f['converged'] / f['runs']:3.0f} %), true tip {num(f['tip_mean_mm'], '5.2f')}"
          f" mm mean ({num(f['tip_max_mm'], '5.2f')} max, {num(f['tip_percent'], '4.2f')} % of "
          f"the length), estimate's backbone {f['backbone_mm']:4.2f} mm "
          f"({f['backbone_percent']:4.2f} % of the length), task {num(f['task_px'], '4.2f')} px, "
          f"tracking {f['tracking_p50_ms']:4.1f} ms p50 / {f['tracking_worst_p99_ms']:4.1f} ms "
          f"worst p99, cycle {f['cycle_worst_p99_ms']:4.1f} ms worst p99")


def tip_differences(markers: list, runs: list) -> dict | None:
    """The true tip error's excess over the marker-based run's on the same reference, over the
    references both converged on (issue 22: within 2 mm); None when none did."""
    theirs = {o.spec.params["index"]: o.result for o in markers}
    excess = [o.result["truth"]["tip_error_mm"] - theirs[i]["truth"]["tip_error_mm"]
              for o in runs if (i := o.spec.params["index"]) in theirs
              and o.result["converged"] and theirs[i]["converged"]]
    if not excess:
        return None
    return {"mean_mm": float(np.mean(excess)), "worst_mm": float(np.max(excess)),
            "within_2mm": int(sum(e <= 2.0 for e in excess)), "references": len(excess)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", choices=sorted(PROFILES), default="ideal")
    ap.add_argument("--references", type=int, default=20)
    ap.add_argument("--duration-s", type=float, default=20.0)
    ap.add_argument("--modes", default=",".join(MODES))
    args = ap.parse_args()
    # Imported by name, not as __main__: the sweep's workers import the run's module.
    from tests.benchmarks.bench_markerless_loop import run_one as worker_run

    modes = args.modes.split(",")
    print(f"markers / markerless / hybrid, {args.profile} profile: {args.references} "
          f"references a size of {args.duration_s:g} s")
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        cal = calibrations(args.profile, Path(tmp))
        specs = [RunSpec({"profile": args.profile, "sections": sections, "index": i,
                          "mode": mode, "duration_s": args.duration_s,
                          "calibration": None if cal.get(sections) is None
                          else str(cal[sections])},
                         f"{sections}_{mode}_{i}", f"{sections} sections {mode} {i}")
                 for sections in (2, 3) for mode in modes for i in range(args.references)]
        result = run_sweep(specs, worker_run, Path(tmp), SweepOptions(), title="markerless",
                           progress_stream=open(os.devnull, "w"))   # noqa: SIM115
    assert not result.failed, [o.error for o in result.failed]
    by = {}
    for o in result.finished:
        by.setdefault((o.spec.params["sections"], o.spec.params["mode"]), []).append(o)
    rows = {}
    for sections in (2, 3):
        for mode in modes:
            runs = by[(sections, mode)]
            row = rows[f"{sections}_{mode}"] = figures([o.result for o in runs])
            report(args.profile, sections, mode, row)
            if mode != "markers" and "markers" in modes:
                d = row["against_markers"] = tip_differences(by[(sections, "markers")], runs)
                print(f"      {mode} against markers, reference by reference: " + (
                    "no reference converged in both" if d is None else
                    f"{d['mean_mm']:+.2f} mm mean, {d['worst_mm']:+.2f} mm worst, within 2 mm "
                    f"on {d['within_2mm']}/{d['references']}"))
            row["unconverged"] = []
            for o in runs:
                if not o.result["converged"]:
                    st = o.result["steady_state"]
                    row["unconverged"].append({"reference": o.spec.params["index"],
                                               "task_px": st["task_px"],
                                               "fault": o.result.get("fault")})
                    print(f"      {o.spec.label}: not converged, task {st['task_px']:.1f} px; "
                          f"{o.result.get('fault') or 'no fault'}")
    if args.modes == ",".join(MODES):      # the README's table: the whole protocol only
        path = write_result(f"markerless_loop_{args.profile}", {
            **result_header(BareDetection().measure()), "references": args.references,
            "duration_s": args.duration_s, "rows": rows})
        print(f"  wrote {path.relative_to(ROOT)}")
    print(f"  wall {time.perf_counter() - t0:.0f} s on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
