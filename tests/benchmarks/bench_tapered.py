"""Benchmark: the tapered three-section robot with four tendons a section routed from the base,
on sampled references (issue 21's "converges on at least 90 % of sampled references, within
the paper's hardware figures"): --profile pcc, static/scenarios/tapered_three_sections.toml on
the PCC plant; --profile realistic, realistic_tapered_three_sections.toml on the Cosserat plant
under gravity, with its friction, backlash, late and miscalibrated camera.

The references are drawn by the paper protocol's sampler (core.reference_sampler) for this
robot: every tendon part inside its section's range, every marker in view. On the realistic
profile they are taught (app.runs.taught_reference): the motors go to a drawn reference's
lengths, the rod comes to rest, and the reference is the shape it rests in (there is no reach
model for this robot; many drawn shapes are ones its tendons cannot hold), and the camera is
calibrated first (`calibrate camera`), as a lab does: a taught shape is on the edge of what
the robot holds, and the camera's 4 mm / 0.4 deg error put most of them past it. Each run starts
retracted and lasts --duration-s, through rendered images and marker detection, a run a
process (app.runs.sweep). Prints the convergence count, the steady state against the paper's
three-section Table 1 (hardware), the settling time and the true tip error.
Run: `make bench` (or `python tests/benchmarks/bench_tapered.py [--profile P] [--references N]`).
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
from app.config.robot_model import model_from_config  # noqa: E402
from app.runs.camera_calibration_run import calibrate_first  # noqa: E402
from app.runs.paper_protocol import PAPER_TABLE1, protocol_config, protocol_run  # noqa: E402
from app.runs.sweep import RunSpec, SweepOptions, run_sweep  # noqa: E402
from app.runs.taught_reference import sample_taught_reference  # noqa: E402
from core.reference_sampler import ReferenceSpace, sample_reference  # noqa: E402
from tests.benchmarks.machine_unit import BareDetection  # noqa: E402
from tests.benchmarks.result_files import read_result, result_header, write_result  # noqa: E402

SCENARIOS = {"pcc": ROOT / "static" / "scenarios" / "tapered_three_sections.toml",
             "realistic": ROOT / "static" / "scenarios" / "realistic_tapered_three_sections.toml",
             # Not tapered: the NiTi robot of fixed-length sections (issue 33), on the same
             # protocol and table.
             "niti": ROOT / "static" / "scenarios" / "niti_three_sections.toml",
             "niti_cosserat": ROOT / "static" / "scenarios" / "niti_three_sections_cosserat.toml"}
TITLES = {"pcc": "tapered 3 sections, 4 tendons a section routed from the base, PCC plant, "
                 "sampled references",
          "realistic": "tapered 3 sections, 4 tendons a section routed from the base, "
                       "realistic Cosserat profile, taught references",
          "niti": "NiTi 3 sections of fixed length, 3 tendons a section routed from the base, "
                  "PCC plant (slack-aware statics), sampled references",
          "niti_cosserat": "NiTi 3 sections of fixed length, 3 tendons a section routed from "
                           "the base, Cosserat plant (a stiff rod under gravity), sampled "
                           "references"}


def run_one(params: dict, folder: Path) -> dict:
    """One reference (app.runs.sweep's run_one): its metrics. A taught one is taught here, in
    the worker (3 s of the Cosserat rod a reference)."""
    base = load_config(SCENARIOS[params["profile"]], need_reference=True)
    base = dataclasses.replace(base, run=dataclasses.replace(base.run,
                                                             duration_s=params["duration_s"]))
    if params.get("calibration"):
        base = apply_camera_calibration(base, Path(params["calibration"]))
    lengths = params["lengths"]
    if lengths is None:
        lengths = sample_taught_reference(np.random.default_rng([2100, params["seed"]]),
                                          base)[0].tolist()
    cfg = protocol_config(base, lengths, params["seed"])
    metrics = protocol_run(cfg, folder, f"tapered, reference {params['seed']}", False)
    return {**metrics, "reference_lengths_m": lengths}


def specs(profile: str, count: int, duration_s: float, calibration: Path | None = None
          ) -> list[RunSpec]:
    model = model_from_config(load_config(SCENARIOS[profile], need_reference=True))
    rng = np.random.default_rng(2100)
    space = ReferenceSpace(model)
    return [RunSpec({"profile": profile, "seed": i, "duration_s": duration_s,
                     "lengths": (None if profile == "realistic"
                                 else sample_reference(rng, space)[0].tolist()),
                     "calibration": None if calibration is None else str(calibration)},
                    f"ref_{i}", f"reference {i}")
            for i in range(count)]


def calibrate(profile: str, folder: Path) -> Path | None:
    """The lab's first step on the realistic profile, whose camera is not where its
    configuration says: `calibrate camera` (app.runs.camera_calibration_run)."""
    if profile != "realistic":
        return None
    lines = []
    found = calibrate_first(load_config(SCENARIOS[profile]),
                            folder / "calibration" / "camera_cal.toml", progress=lines.append)
    fits = [line for line in lines if line.startswith(("fit", "calibration failed"))]
    print(f"  calibrate camera: {fits[0] if fits else lines[-1]}"
          + ("" if found else " (refused: the runs use the configured camera)"))
    return found


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", choices=sorted(SCENARIOS), default="pcc")
    ap.add_argument("--references", type=int, default=20)
    ap.add_argument("--duration-s", type=float, default=20.0)
    args = ap.parse_args()
    # Imported by name, not as __main__: the sweep's workers import the run's module.
    from tests.benchmarks.bench_tapered import run_one as worker_run

    print(f"{TITLES[args.profile]}: {args.references} references of {args.duration_s:g} s")
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        calibration = calibrate(args.profile, Path(tmp))
        result = run_sweep(specs(args.profile, args.references, args.duration_s, calibration),
                           worker_run, Path(tmp),
                           SweepOptions(), title="tapered",
                           progress_stream=open(os.devnull, "w"))   # noqa: SIM115
    wall = time.perf_counter() - t0
    assert not result.failed, [o.error for o in result.failed]
    metrics = [o.result for o in result.finished]
    converged = [m for m in metrics if m["converged"]]
    print(f"  converged {len(converged)}/{len(metrics)} "
          f"({100 * len(converged) / len(metrics):.0f} %; target at least 90 %)")
    row = {"references": len(metrics), "converged": len(converged),
           "duration_s": args.duration_s, "wall_s": wall, "unconverged": []}
    for o in result.finished:
        if not o.result["converged"]:
            st = o.result["steady_state"]
            row["unconverged"].append({"reference": o.spec.label, "task_px": st["task_px"],
                                       "task_mm": st["task_mm"],
                                       "fault": o.result.get("fault")})
            print(f"    {o.spec.label}: not converged, task {st['task_px']:.1f} px / "
                  f"{st['task_mm']:.1f} mm, config {st['config_px']:.1f} px / "
                  f"{st['config_mm']:.1f} mm; {o.result.get('fault') or 'no fault'}")
    if converged:
        paper = PAPER_TABLE1[3]
        for key in ("task_px", "task_mm", "config_px", "config_mm"):
            values = np.array([m["steady_state"][key] for m in converged])
            row[key] = [float(values.mean()), float(values.std())]
            row[f"{key}_max"] = float(values.max())
            print(f"  steady state {key:>9}: {values.mean():5.2f} +- {values.std():4.2f}, max "
                  f"{values.max():5.2f} (paper's hardware, 3 sections: {paper[key][0]} +- "
                  f"{paper[key][1]})")
        # Within the paper's 3 px / 3 mm, in task and in configuration space, each reference.
        row["within_3px_3mm"] = {space: int(sum(
            m["steady_state"][f"{space}_px"] <= 3.0 and m["steady_state"][f"{space}_mm"] <= 3.0
            for m in converged)) for space in ("task", "config")}
        print(f"  within 3 px and 3 mm: task space {row['within_3px_3mm']['task']}, "
              f"configuration space {row['within_3px_3mm']['config']} of {len(metrics)}")
        settle = np.array([m["settling_time_s"]["relaxed"] for m in converged
                           if m["settling_time_s"]["relaxed"] is not None])
        tips = np.array([m["truth"]["tip_error_mm"] for m in converged])
        row.update(settling_s=[float(settle.mean()), float(settle.std())] if settle.size
                   else None, tip_mean_mm=float(tips.mean()), tip_max_mm=float(tips.max()))
        print(f"  settling (relaxed) {settle.mean():.1f} +- {settle.std():.1f} s; true tip "
              f"error {tips.mean():.2f} mean, {tips.max():.2f} max mm; state estimate's "
              f"backbone {np.mean([m['truth']['estimate_backbone_mm'] for m in metrics]):.2f} "
              "mm")
    else:
        print("  no reference converged: no steady state to give")
    print(f"  wall {wall:.1f} s on {os.cpu_count()} cores")
    # One result for both profiles: the other's row kept as it was measured.
    try:
        profiles = read_result("tapered")["profiles"]
    except FileNotFoundError:
        profiles = {}
    header = result_header(BareDetection().measure())
    profiles[args.profile] = {**header, **row}       # each row says where it was measured
    path = write_result("tapered", {**header, "profiles": profiles})
    print(f"wrote {path.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
