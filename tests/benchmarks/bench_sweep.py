"""Benchmark: the sweep runner (app.runs.sweep) on compare's runs of 20 s on the PCC plant (the
ideal profile, 2 sections, no run.mcap).

1. Its own overhead: sweeps of --runs and twice as many runs on one process, their wall time
   against the sum of the runs' own (each timed inside its worker): what a run costs beyond
   itself (hand-over, writing) and what a sweep costs once (the worker's start), as a share of a
   run (issue 20's target: at most 5 % of a 20 s run).
2. Scale: the same sweep on processes and on a local Ray, both with every core, side by side:
   runs a minute, and what a core gives.
Run: `make bench` (or `python tests/benchmarks/bench_sweep.py [--runs N]`).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from app.runs.compare import run_one, sweep_specs  # noqa: E402
from app.runs.sweep import SweepOptions, run_sweep  # noqa: E402


def sweep(specs, options: SweepOptions) -> tuple[float, float]:
    """(the sweep's wall time, the sum of its runs' own) in s."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        result = run_sweep(specs, run_one, Path(tmp), options, title="bench",
                           progress_stream=open(os.devnull, "w"))   # noqa: SIM115
        wall = time.perf_counter() - t0
    assert not result.failed, [o.error for o in result.failed]
    return wall, sum(o.wall_s for o in result.finished)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=8)
    args = parser.parse_args()
    laws = ("paper", "end_effector")
    specs = sweep_specs(args.runs // len(laws), 20.0, laws, ("ideal",), (2,), False)
    cores = os.cpu_count() or 1
    print(f"sweep of {len(specs)} compare runs (ideal, 2 sections, 20 s each):")

    # Two sizes on one process: what each run costs beyond itself, and what the sweep costs
    # once (the worker's start, the modules it imports, its stop).
    twice = sweep_specs(args.runs, 20.0, laws, ("ideal",), (2,), False)
    # The first sweep of a process also starts multiprocessing's fork server (and imports the
    # run's modules there): paid once a process, measured on its own.
    first_wall, first_runs = sweep(specs[:1], SweepOptions(jobs=1))
    wall, runs = sweep(specs, SweepOptions(jobs=1))
    wall2, runs2 = sweep(twice, SweepOptions(jobs=1))
    per_run = runs2 / len(twice)
    each = ((wall2 - runs2) - (wall - runs)) / (len(twice) - len(specs))
    once = (wall - runs) - each * len(specs)
    total = (wall2 - runs2) / len(twice)
    print(f"  processes, 1 at once, {len(specs)} and {len(twice)} runs of {per_run:.2f} s each: "
          f"{1e3 * each:.0f} ms a run beyond itself, {once:.2f} s once a sweep; over "
          f"{len(twice)} runs {1e3 * total:.0f} ms a run, {100 * total / per_run:.1f} % of a "
          f"run's wall time ({100 * total / 20.0:.2f} % of its 20 s)", flush=True)
    print(f"  the first sweep of a process: {first_wall - first_runs:.2f} s beyond its run (the "
          f"fork server's start)", flush=True)

    # Every core, both backends, both sizes: the rate a sweep keeps once going (the slope)
    # and what it costs to start (a local Ray: its processes, each worker importing the run's
    # modules).
    rates = {}
    for backend in ("processes", "ray"):
        try:
            wall, _ = sweep(specs, SweepOptions(backend=backend, jobs=cores))
            wall2, _ = sweep(twice, SweepOptions(backend=backend, jobs=cores))
        except Exception as exc:  # noqa: BLE001 - Ray not installed: say so, go on
            print(f"  {backend}: not measured ({exc})")
            continue
        slope = (wall2 - wall) / (len(twice) - len(specs))
        rates[backend] = 60.0 / slope
        print(f"  {backend}, {cores} at once: {len(specs)} runs in {wall:.1f} s, {len(twice)} in "
              f"{wall2:.1f} s: {rates[backend]:.1f} runs a minute once going "
              f"({rates[backend] / cores:.1f} a core), {wall - slope * len(specs):.1f} s to "
              f"start", flush=True)
    if rates:
        best = max(rates.values()) / cores
        print(f"  a 64-core cluster at that rate a core: about {64 * best:.0f} runs a minute "
              f"(the runs share nothing; the driver hands over a run in milliseconds)")


if __name__ == "__main__":
    main()
