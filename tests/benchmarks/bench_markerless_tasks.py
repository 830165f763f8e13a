"""Benchmark: the shipped tasks (pick, pour, pull) tracked by markers, without them, and hybrid.

Modes as in bench_markerless_loop.py: "markers" (the task file as shipped), "markerless"
(`[camera] tracking = "markerless"`, `[sim] draw_markers = false`) and "hybrid" (markers drawn,
tracking = "markerless"). The gripper's jaws and the cup it holds are in the camera's view and
in the body's gate (core.markerless_fit leaves out what lies past the end effector's cap).
Trials in simulation, a process each (app.tasks.runner.run_task, as `python -m app task`),
judged by the simulated world; seeds 0..N-1, the same for every mode.

Prints, per task and mode: trials that succeeded, the mean trial (simulated s), the worst
waypoint's final image error (px) and why the failures failed; keeps them in
tests/benchmarks/results/tasks.json (the README's tasks table: `make readme`).
Run: `make bench` (or `python tests/benchmarks/bench_markerless_tasks.py [--trials N]
[--tasks ...] [--modes ...]`).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from app.runs.sweep import SweepOptions  # noqa: E402
from app.tasks.runner import run_task  # noqa: E402
from app.tasks.task_file import load_task  # noqa: E402
from tests.benchmarks.bench_markerless_loop import MODES, with_mode  # noqa: E402
from tests.benchmarks.machine_unit import BareDetection  # noqa: E402
from tests.benchmarks.result_files import result_header, write_result  # noqa: E402

TASKS = ("pouring", "cup_stacking", "drawer_pulling")


def task_in_mode(name: str, mode: str):
    task = load_task(ROOT / "static" / "tasks" / f"{name}.toml")
    task.config = with_mode(task.config, mode)
    return task


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--tasks", nargs="+", choices=TASKS, default=list(TASKS))
    ap.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES))
    ap.add_argument("--jobs", type=int, default=None, help="trials at once (default: cores)")
    args = ap.parse_args()
    print(f"{args.trials} trials a task and mode (seeds 0-{args.trials - 1}), simulated, "
          "judged by the world")
    print(f"{'task':<16}{'tracking':<12}{'succeeded':>10}{'trial (s)':>11}"
          f"{'worst wp (px)':>15}{'wall (s)':>10}  failures")
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.tasks:
            for mode in args.modes:
                tic = time.perf_counter()
                summary = run_task(task_in_mode(name, mode), args.trials,
                                   Path(tmp) / f"{name}_{mode}",
                                   options=SweepOptions(jobs=args.jobs))
                trials = summary["trials_detail"]
                worst = max((max(t["waypoint_errors_px"], default=0.0) for t in trials
                             if t["success"]), default=float("nan"))
                why = Counter(t["reason"].split(":")[0] for t in trials if not t["success"])
                why.update(f["error"].splitlines()[-1][:60] for f in summary["failed"])
                print(f"{name:<16}{mode:<12}{summary['successes']:>5} / {args.trials:<3}"
                      f"{summary['mean_trial_s']:>11.1f}{worst:>15.2f}"
                      f"{time.perf_counter() - tic:>10.0f}  "
                      + ("; ".join(f"{n} x {w}" for w, n in why.items()) or "-"), flush=True)
                rows.setdefault(name, {})[mode] = {
                    "trials": args.trials, "successes": summary["successes"],
                    "mean_trial_s": summary["mean_trial_s"], "worst_waypoint_px": worst,
                    "failures": dict(why), "wall_s": time.perf_counter() - tic}
    if set(args.tasks) == set(TASKS) and set(args.modes) == set(MODES):   # the whole table
        path = write_result("tasks", {**result_header(BareDetection().measure()), "rows": rows})
        print(f"wrote {path.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
