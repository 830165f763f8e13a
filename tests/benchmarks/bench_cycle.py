"""Benchmark: the control cycle (detect + estimate + control) at 1280x720, the simulated camera's
render, and whole experiments against real time, in ms and in bare detections (bd: measured
first and between the runs, tests/benchmarks/machine_unit.py, since the machine drifts).

The cycles are those of real servo runs: the paper protocol's random references (the loop's own
code, markers tracked in windows, the periodic full-frame search included), on one core with
OpenCV on one thread. Targets (issue 12): cycle p99 <= 1 bd with 2 and 3 sections; an experiment
costs <= 3 bd per cycle; and at least 5x real time at 10 Hz.
Run: `make bench` (or `python tests/benchmarks/bench_cycle.py [--trials N] [--seconds S]`).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from app.runs.experiment import run_experiment  # noqa: E402
from app.runs.paper_protocol import protocol_configs  # noqa: E402
from tests.benchmarks.machine_unit import BareDetection, Units  # noqa: E402


def pin_to_one_core() -> str:
    try:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
        where = f"core {min(os.sched_getaffinity(0))}"
    except (AttributeError, OSError):
        where = "all cores (affinity not supported)"
    cv2.setNumThreads(1)
    return where


def bench(sections: int, trials: int, seconds: float, bare: BareDetection) -> None:
    cycle, detect, estimate, control, render = [], [], [], [], []
    full_cycles, full_searches, cycles = [], 0, 0
    sim_s = wall_s = 0.0
    converged = 0
    for cfg in protocol_configs(sections, trials, seed0=500):
        cfg = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, duration_s=seconds))
        bare.measure()          # the unit, between the runs: it follows the machine's drift
        result = run_experiment(cfg)
        m = result.metrics
        sim_s += m["sim_seconds"]
        wall_s += m["wall_seconds"]
        converged += bool(m["converged"])
        for rec in result.records[1:]:       # the first cycle: nothing to track yet
            t = rec.timings_ms
            if "detect" not in t:
                continue
            total = t["detect"] + t["estimate"] + t["control"]
            cycle.append(total)
            detect.append(t["detect"])
            estimate.append(t["estimate"])
            control.append(t["control"])
            if rec.full_frame_search:
                full_searches += 1
                full_cycles.append(total)
        render.extend(result.sim_ms[1:])   # the scheduler's world step: plant and render
        cycles += len(result.records)
    unit = Units(bare.measure())

    def line(label, ms):
        ms = np.asarray(ms)
        return (f"  {label:<34} p50 {unit(np.percentile(ms, 50))}   "
                f"p99 {unit(np.percentile(ms, 99))}")

    print(f"\n{sections} sections, 1280x720: {trials} random references x {seconds:g} s at 10 Hz "
          f"({len(cycle)} cycles; {converged}/{trials} converged)")
    print(f"  {unit.header()}, measured between the runs")
    print(line("marker detection + depth", detect))
    print(line("state estimation", estimate))
    print(line("servo law + command", control))
    print(line("cycle: detect + estimate + control", cycle))
    share = 100.0 * full_searches / max(len(cycle), 1)
    if full_cycles:
        print(f"  of which whole-frame searches: {full_searches} ({share:.1f} %), "
              f"cycle p50 {unit(np.median(full_cycles))}")
    print(line("simulated world step (render + plant)", render))
    per_cycle = wall_s / cycles * 1e3
    p99 = np.percentile(cycle, 99) / unit.bare_ms
    print(f"  experiment: {per_cycle:.2f} ms a cycle = {per_cycle / unit.bare_ms:.2f} bd, "
          f"{sim_s / wall_s:.1f}x real time")
    print(f"  targets: cycle p99 <= 1 bd: {'met' if p99 <= 1 else 'NOT met'} ({p99:.2f}); "
          f"experiment <= 3 bd a cycle: "
          f"{'met' if per_cycle / unit.bare_ms <= 3 else 'NOT met'}; "
          f">= 5x real time: {'met' if sim_s / wall_s >= 5 else 'NOT met'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=6)
    parser.add_argument("--seconds", type=float, default=20.0)
    args = parser.parse_args()
    print(f"pinned to {pin_to_one_core()}, OpenCV threads: {cv2.getNumThreads()}")
    for sections in (2, 3):
        bare = BareDetection()
        bare.measure(frames=20)
        bench(sections, args.trials, args.seconds, bare)


if __name__ == "__main__":
    main()
