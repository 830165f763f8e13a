"""The digital twin on three benches: `make bench-twin`.

`experiment` on static/robots/twin_two_sections.toml (the default reference, the real driver
through the real SDK on the emulated bench, on the wall clock) on a realistic bench (1 Mbps,
return delay 500 us, latency timer 1 ms), a slow one (57600 baud, the FTDI default 16 ms) and a
noisy one (1 garbled reply byte in 5,000, 1 lost reply in 500) for 60 s. Prints, per bench:
converged, fault, settling time, the true tip error, the bus errors and the cycles whose read
failed, the cycle time. Then the paper's three tasks (static/tasks/) on the realistic bench, as
`task TASK --config static/robots/twin_two_sections.toml` runs them, the gripper an emulated
servo whose horn the objects follow: success as the world judges it, the wall time, the goals
past the stops. Exits 1 if a run did not converge or faulted, a task failed, or a goal passed
the physical stops. Keeps its figures in tests/benchmarks/results/twin.json (the README's twin
table: `make readme`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from app.runs.experiment import run_experiment  # noqa: E402
from app.tasks.runner import run_task  # noqa: E402
from app.tasks.task_file import load_task  # noqa: E402
from tests.app.devices.twin_setup import TWIN, TWIN_THREE, twin_config  # noqa: E402
from tests.benchmarks.machine_unit import BareDetection  # noqa: E402
from tests.benchmarks.result_files import RESULTS, read_result, result_header, write_result  # noqa: E402

BENCHES = {
    "realistic": ({}, 30.0),
    "slow": ({"baudrate": 57600, "latency_timer_ms": 16.0}, 30.0),
    "noisy": ({"garble_rate": 1 / 5000, "loss_rate": 1 / 500}, 60.0),
}


# Each on the twin of its robot (the drawer's is the three-section one, its camera further back).
TASKS = {"cup_stacking": TWIN, "pouring": TWIN, "drawer_pulling": TWIN_THREE}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--bench", choices=sorted(BENCHES), action="append")
    parser.add_argument("--task", choices=sorted(TASKS), action="append")
    args = parser.parse_args()
    broken, rows = 0, {"benches": {}, "tasks": {}}
    if args.task is None or args.bench is not None:
        broken += run_benches(args.bench or list(BENCHES), rows["benches"])
    if args.task is not None or args.bench is None:
        broken += run_tasks(args.task or list(TASKS), rows["tasks"])
    # A part run (--bench, --task) replaces its own rows and keeps the others'.
    old = read_result("twin") if (RESULTS / "twin.json").exists() else {}
    for key in rows:
        rows[key] = {**old.get(key, {}), **rows[key]}
    path = write_result("twin", {**result_header(BareDetection().measure()), **rows})
    print(f"wrote {path.relative_to(ROOT)}")
    return 1 if broken else 0


def run_benches(names: list[str], rows: dict) -> int:
    broken = 0
    print(f"{'bench':>9} | converged | fault | settling s | true tip mm | bus errors | "
          "reads failed | cycle p50 / p99 ms | goals past the stops")
    for name in names:
        keys, duration_s = BENCHES[name]
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(tmp)
            result = run_experiment(twin_config(folder, duration_s, **keys))
            state = json.loads((folder / "twin_tendons.twin.json").read_text())
        m, d = result.metrics, result.metrics["devices"]
        violations = sum(len(v) for v in state["violations_last_run"].values())
        settling = m["settling_time_s"]["stringent"]
        print(f"{name:>9} | {m['converged']!s:>9} | {'yes' if result.fault else 'no':>5} | "
              f"{'-' if settling is None else f'{settling:.2f}':>10} | "
              f"{m['truth']['tip_error_mm']:11.2f} | {d['bus errors']:10d} | "
              f"{d['replies missed']:12d} | {m['cycle_ms']['p50']:7.1f} / "
              f"{m['cycle_ms']['p99']:5.1f} | {violations}", flush=True)
        if result.fault:
            print(f"          fault: {result.fault}")
        rows[name] = {"converged": bool(m["converged"]),
                      "fault": str(result.fault) if result.fault else None,
                      "settling_s": settling, "tip_error_mm": m["truth"]["tip_error_mm"],
                      "bus_errors": d["bus errors"], "replies_missed": d["replies missed"],
                      "cycle_p50_ms": m["cycle_ms"]["p50"], "cycle_p99_ms": m["cycle_ms"]["p99"],
                      "duration_s": duration_s, "violations": violations}
        broken += (not m["converged"]) or bool(result.fault) or violations > 0
    return broken


def run_tasks(names: list[str], rows: dict) -> int:
    broken = 0
    print(f"\n{'task':>15} | success | wall s | goals past the stops | reason")
    for name in names:
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(tmp)
            task = load_task(ROOT / "static/tasks" / f"{name}.toml")
            cfg = twin_config(folder, twin=TASKS[name])
            summary = run_task(dataclasses.replace(task, config=cfg), 1, folder / "out")
            state = json.loads(next(folder.glob("*.twin.json")).read_text())
        trial = summary["trials_detail"][0]
        violations = sum(len(v) for v in state["violations_last_run"].values())
        print(f"{name:>15} | {trial['success']!s:>7} | {trial['duration_s']:6.1f} | "
              f"{violations:20d} | {trial['reason'] or ''}", flush=True)
        rows[name] = {"success": bool(trial["success"]), "duration_s": trial["duration_s"],
                      "reason": trial["reason"], "violations": violations}
        broken += (not trial["success"]) or violations > 0
    return broken


if __name__ == "__main__":
    sys.exit(main())
