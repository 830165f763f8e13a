"""The regression gate (`make bench-check`): a fixed set of figures, each in bare detections (bd,
tests/benchmarks/machine_unit.py) measured beside it in the same run, against
tests/benchmarks/baseline.json. Prints one table (figure, baseline, now, ratio, ok or REGRESSED)
and exits 1 naming every figure worse than its tolerance allows.

The figures (all lower is better):
  cycle_p50_bd, cycle_p99_bd   the control cycle (detection + estimation + control), over the
                               experiments below (the first cycle of each left out)
  experiment_2_bd_per_cycle,   an experiment's wall time a simulated cycle, run.mcap on, default
  experiment_3_bd_per_cycle    settings: the shipped scenario and two random references, median
  solver_p99_bd,               the reference-shape solver (AMoRPH) over 30 random reachable goals
  solver_obstacle_p99_bd       a robot (2 and 3 sections), without and with an obstacle beside
                               the robot (a 10 bd budget, GATE_BUDGET_BD); gave-up goals are
                               counted
  solver_mixed_obstacle_p99_bd the same with goals anywhere in the reach sphere, reachable or
                               not (30 a robot): blocked and unreachable goals' time included
  markerless_frame_p99_bd      a markerless frame (core.markerless_tracker) of a moving robot
  cosserat_bd_per_period       the Cosserat plant's wall time a 0.1 s period, 2 sections
  sweep_overhead_bd_per_run    what a sweep costs a run beyond the run itself (one process)
  click_preview_bd             the app's part of click-to-preview (solve and scene), median

`--update` (`make bench-check UPDATE=1`) writes the baseline from this run: an accepted
regression is a baseline change in the same commit, with the reason in its message. The same
run's figures then go to tests/benchmarks/results/bench_check.json, which `make readme` reads
(only then: a plain check leaves the README's speed table and its result as they are).
`--inject-estimate-sleep-ms MS` adds a sleep to the loop's state estimate, in this process only:
the gate must then fail naming the cycle figures (its own check).
Run: `make bench-check` (or `python tests/benchmarks/bench_check.py [--update]`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
import time
from pathlib import Path

# As app/__init__.py sets it for the command line, before numpy is first imported (here).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from tests.benchmarks.machine_unit import BareDetection  # noqa: E402
from tests.benchmarks.result_files import result_header, write_result  # noqa: E402

BASELINE = Path(__file__).with_name("baseline.json")
# A figure's tolerance when the baseline is first written: a ratio now / baseline above it is a
# regression. Medians hold within ~15 % on a quiet machine; tails (p99) and the small sweep
# overhead move more from run to run.
TOLERANCE = {"cycle_p50_bd": 1.25, "cycle_p99_bd": 1.5, "experiment_2_bd_per_cycle": 1.25,
             "experiment_3_bd_per_cycle": 1.25, "solver_p99_bd": 1.6,
             "solver_obstacle_p99_bd": 1.5, "solver_mixed_obstacle_p99_bd": 1.5,
             "markerless_frame_p99_bd": 1.5,
             "cosserat_bd_per_period": 1.25, "sweep_overhead_bd_per_run": 2.0,
             "click_preview_bd": 1.5}
# The project's own targets, where it has one (issue 30), printed beside.
TARGET = {"cycle_p99_bd": 1.0, "experiment_2_bd_per_cycle": 3.0,
          "experiment_3_bd_per_cycle": 3.0, "solver_obstacle_p99_bd": 13.0,
          "solver_mixed_obstacle_p99_bd": 13.0}


def experiments(bare: BareDetection, seconds: float) -> dict:
    """Per-cycle wall time of experiments with run.mcap on, and the cycle's p50 / p99, in bd."""
    from app.config import load_config
    from app.runs.experiment import run_experiment
    from app.runs.paper_protocol import protocol_configs

    out, cycles = {}, []
    for n, scenario in ((2, "two_sections.toml"), (3, "three_sections.toml")):
        configs = [load_config(ROOT / "static" / "scenarios" / scenario)]
        configs += protocol_configs(n, 2, seed0=700)
        per_cycle = []
        for cfg in configs:
            cfg = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run,
                                                                   duration_s=seconds))
            with tempfile.TemporaryDirectory() as tmp:
                result = run_experiment(cfg, mcap_path=Path(tmp) / "run.mcap")
            m = result.metrics
            if "run_mcap" in m:
                raise RuntimeError(f"run.mcap: {m['run_mcap']}")
            bd = bare.measure(frames=6, repeats=5)
            per_cycle.append(m["wall_seconds"] * 1e3 / m["cycles"] / bd)
            cycles += [sum(r.timings_ms[k] for k in ("detect", "estimate", "control")) / bd
                       for r in result.records[1:] if "detect" in r.timings_ms]
        out[f"experiment_{n}_bd_per_cycle"] = float(np.median(per_cycle))
    out["cycle_p50_bd"] = float(np.percentile(cycles, 50))
    out["cycle_p99_bd"] = float(np.percentile(cycles, 99))
    return out


# The solver's time budget with an obstacle, in bd: the app's (core.amorph's
# INTERACTIVE_BUDGET_MS, 40 ms) on the machine where the budget was chosen (1 bd = 3.9 ms). A
# budget in ms would make the figures the machine's: a goal given up takes the whole budget, so
# on a machine twice as fast (1 bd = 1.9 ms) the same solver's p99 read twice the bd.
GATE_BUDGET_BD = 10.0


def solver(bare: BareDetection, goals: int) -> tuple[dict, dict]:
    from core.amorph import Goal, SolverOptions, solve
    from tests.benchmarks.bench_amorph import goals_for, obstacle_in_the_way

    budget_ms = GATE_BUDGET_BD * bare.measure(frames=6, repeats=5)
    free, free_ok, blocked = [], [], []
    counts = {"reached": 0, "gave_up": 0, "refused": 0}
    for n in (2, 3):
        robot, points = goals_for(n, goals, seed=300 + n)
        solve(Goal(point_camera_m=tuple(points[0])), robot)            # warm-up
        for i, g in enumerate(points):
            plain = solve(Goal(point_camera_m=tuple(g)), robot)
            free.append(plain.solve_ms)
            free_ok.append(plain.reachable)
            opts = SolverOptions(obstacles=(obstacle_in_the_way(robot, g, i),),
                                 clearance_m=0.03, time_budget_ms=budget_ms)
            sol = solve(Goal(point_camera_m=tuple(g)), robot, opts)
            blocked.append(sol.solve_ms)
            counts["reached"] += bool(sol.reachable)
            counts["gave_up"] += bool(sol.gave_up)
            counts["refused"] += not sol.reachable and not sol.gave_up
    mixed, mixed_counts = _mixed_goals(goals, budget_ms)
    bd = bare.measure(frames=6, repeats=5)
    free_reached = sum(bool(s) for s in free_ok)
    if free_reached < len(free):
        raise RuntimeError(f"the solver reached {free_reached} of {len(free)} reachable goals "
                           "without an obstacle")
    return ({"solver_p99_bd": float(np.percentile(free, 99)) / bd,
             "solver_obstacle_p99_bd": float(np.percentile(blocked, 99)) / bd,
             "solver_mixed_obstacle_p99_bd": float(np.percentile(mixed, 99)) / bd},
            {"solver_goals": len(free), "obstacle_goals": 2 * goals, **counts, **mixed_counts,
             "solver_mixed_obstacle_p50_bd": float(np.median(mixed)) / bd,
             "solver_p50_bd": float(np.median(free)) / bd,
             "solver_obstacle_p50_bd": float(np.median(blocked)) / bd})


def _mixed_goals(goals: int, budget_ms: float) -> tuple[list, dict]:
    """Goals anywhere in the reach sphere (reachable or not), the obstacle beside each, the
    budget: the solve times (ms) and what became of them. A goal given up on that is
    reached without the obstacle is solved again without a budget: reached then, it counts as
    a reachable goal given up (the issue's 0)."""
    from core.amorph import Goal, SolverOptions, solve
    from tests.benchmarks.bench_amorph import obstacle_in_the_way, workspace_goals

    times = []
    counts = {"mixed_goals": 0, "mixed_reached": 0, "mixed_refused": 0, "mixed_gave_up": 0,
              "mixed_reachable_gave_up": 0}
    for n in (2, 3):
        robot, points = workspace_goals(n, goals, seed=900 + n)
        for i, g in enumerate(points):
            budgeted = SolverOptions(obstacles=(obstacle_in_the_way(robot, g, i),),
                                     clearance_m=0.03, time_budget_ms=budget_ms)
            sol = solve(Goal(point_camera_m=tuple(g)), robot, budgeted)
            times.append(sol.solve_ms)
            counts["mixed_goals"] += 1
            counts["mixed_reached"] += bool(sol.reachable)
            counts["mixed_gave_up"] += bool(sol.gave_up)
            counts["mixed_refused"] += not sol.reachable and not sol.gave_up
            if sol.gave_up and solve(Goal(point_camera_m=tuple(g)), robot).reachable:
                unbudgeted = dataclasses.replace(budgeted, time_budget_ms=None)
                counts["mixed_reachable_gave_up"] += bool(
                    solve(Goal(point_camera_m=tuple(g)), robot, unbudgeted).reachable)
    return times, counts


def markerless(bare: BareDetection, frames: int) -> dict:
    from app.config import load_config
    from app.config.robot_model import model_from_config
    from core.markerless_tracker import MarkerlessTracker
    from core.reference_sampler import ReferenceSpace, sample_reference
    from drivers.sim.render import RenderParams, SceneRenderer

    model = model_from_config(load_config(ROOT / "static" / "scenarios" / "three_sections.toml"))
    renderer = SceneRenderer(model.intrinsics, model.cam_T_base, model.sections,
                             RenderParams(body_radius_m=float(model.body_radius_m[0]),
                                          draw_markers=False, seed=1))
    rng = np.random.default_rng(0)
    space = ReferenceSpace(model)
    lengths, _ = sample_reference(rng, space)
    goal, _ = sample_reference(rng, space)
    tracker, times = MarkerlessTracker(model), []
    for _ in range(frames + 1):
        lengths = lengths + np.clip(goal - lengths, -0.02 / 30, 0.02 / 30)
        _, depth = renderer.render(model.bend_from_lengths(lengths))
        t0 = time.perf_counter()
        tracker.observe(depth, 0.001, lengths)
        times.append((time.perf_counter() - t0) * 1e3)
    bd = bare.measure(frames=6, repeats=5)
    return {"markerless_frame_p99_bd": float(np.percentile(times[1:], 99)) / bd}


def cosserat(bare: BareDetection, seconds: float) -> tuple[dict, dict]:
    from tests.benchmarks.bench_plant import plant_ratio

    plant_ratio(2, 0.2)                  # numba's compiled kernels loaded, the rod built once
    ratio, per_period_ms = plant_ratio(2, seconds)
    bd = bare.measure(frames=6, repeats=5)
    return {"cosserat_bd_per_period": per_period_ms / bd}, {"cosserat_x_real_time": ratio}


def sweep_overhead(bare: BareDetection, runs: int) -> dict:
    from app.runs.compare import run_one, sweep_specs
    from app.runs.sweep import SweepOptions, run_sweep

    def once(specs) -> tuple[float, float]:
        with tempfile.TemporaryDirectory() as tmp, open(os.devnull, "w") as quiet:
            t0 = time.perf_counter()
            result = run_sweep(specs, run_one, Path(tmp), SweepOptions(jobs=1), title="check",
                               progress_stream=quiet)
            wall = time.perf_counter() - t0
        if result.failed:
            raise RuntimeError(f"sweep: {[o.error for o in result.failed]}")
        return wall, sum(o.wall_s for o in result.finished)

    specs = sweep_specs(runs, 2.0, ("paper",), ("ideal",), (2,), False)
    once(specs[:1])                      # the fork server's start, paid once a process
    wall, inside = once(specs)
    bd = bare.measure(frames=6, repeats=5)
    return {"sweep_overhead_bd_per_run": (wall - inside) * 1e3 / len(specs) / bd}


def click_preview(bare: BareDetection, clicks: int) -> dict:
    from app.config import load_config
    from app.ui.operator_app import OperatorApp
    from app.ui.panels.goal import DEPTH_MODE
    from core.camera_model import project
    from core.reference_sampler import ReferenceSpace, sample_reference

    app = OperatorApp(load_config(None), port=0)
    try:
        model = app.runtime.model
        space, rng = ReferenceSpace(model), np.random.default_rng(5)
        app.goal.depth_mode.value = DEPTH_MODE
        times = []
        for _ in range(clicks + 1):
            # A click where a reachable shape puts the tip, at its depth: a goal that previews.
            tip = model.tips_camera(sample_reference(rng, space)[0])[-1]
            app.goal.depth_z.value = float(tip[2])
            u, v = project(tip[None], model.intrinsics)[0]
            t0 = time.perf_counter()
            app.goal.preview_pixel((float(u), float(v)))
            times.append((time.perf_counter() - t0) * 1e3)
    finally:
        app.close()
    bd = bare.measure(frames=6, repeats=5)
    return {"click_preview_bd": float(np.median(times[1:])) / bd}


def inject_estimate_sleep(ms: float) -> None:
    """The gate's own check: every state estimate of the loop sleeps ms first."""
    import app.control.loop as loop

    real = loop.estimate_shape

    def slow(*args, **kwargs):
        time.sleep(ms * 1e-3)
        return real(*args, **kwargs)

    loop.estimate_shape = slow


def measure(args) -> tuple[dict, dict, float]:
    """(figures, context, the run's bd in ms)."""
    cv2.setNumThreads(1)
    bare = BareDetection()
    bare.measure(frames=10, repeats=5)
    figures, context = {}, {}
    steps = [("experiments", lambda: (experiments(bare, args.seconds), {})),
             ("solver", lambda: solver(bare, args.goals)),
             ("markerless", lambda: (markerless(bare, 120), {})),
             ("cosserat", lambda: cosserat(bare, 3.0)),
             ("sweep", lambda: (sweep_overhead(bare, 4), {})),
             ("click-to-preview", lambda: (click_preview(bare, 60), {}))]
    for name, step in steps:
        t0 = time.perf_counter()
        got, more = step()
        figures.update(got)
        context.update(more)
        print(f"  measured {name} in {time.perf_counter() - t0:.1f} s", flush=True)
    return figures, context, bare.measure(frames=0)


def compare(baseline: dict, figures: dict) -> tuple[list[str], list[str]]:
    """(table lines, the names of the figures that regressed)."""
    base = baseline.get("figures", {})
    lines = [f"{'figure':<28} {'baseline':>9} {'now':>9} {'ratio':>6}  {'tolerance':>9}  "
             f"{'target':>6}  verdict"]
    regressed = []
    for name in TOLERANCE:
        now = figures[name]
        target = TARGET.get(name)
        target_s = f"{target:6.2f}" if target is not None else f"{'':6}"
        if name not in base:
            lines.append(f"{name:<28} {'-':>9} {now:9.3f} {'-':>6}  {'-':>9}  {target_s}  "
                         f"new (no baseline)")
            continue
        b = base[name]
        ratio = now / b["value"]
        ok = ratio <= b["tolerance"]
        if not ok:
            regressed.append(name)
        lines.append(f"{name:<28} {b['value']:9.3f} {now:9.3f} {ratio:6.2f}  "
                     f"{b['tolerance']:9.2f}  {target_s}  {'ok' if ok else 'REGRESSED'}")
    return lines, regressed


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--update", action="store_true", help="write the baseline from this run")
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated s an experiment")
    ap.add_argument("--goals", type=int, default=30, help="random goals a robot, the solver")
    ap.add_argument("--inject-estimate-sleep-ms", type=float, default=0.0,
                    help="the gate's own check: sleep this long in every state estimate")
    args = ap.parse_args()
    if args.inject_estimate_sleep_ms:
        inject_estimate_sleep(args.inject_estimate_sleep_ms)
    t0 = time.perf_counter()
    figures, context, bd_ms = measure(args)
    elapsed = time.perf_counter() - t0
    header = result_header(bd_ms)
    baseline = json.loads(BASELINE.read_text()) if BASELINE.exists() else {}
    lines, regressed = compare(baseline, figures)
    # A reachable goal given up is a failure whatever the times (each of these goals is a sampled
    # shape's tip, and a solve without a time budget reaches every one of them with the
    # obstacle): no more than the baseline had.
    allowed = baseline.get("context", {}).get("gave_up", 0)
    if context["gave_up"] > allowed:
        regressed.append("gave_up")
        lines.append(f"{'gave_up (reachable goals)':<28} {allowed:9d} {context['gave_up']:9d} "
                     f"{'-':>6}  {'-':>9}  {0:6d}  REGRESSED")
    if context["mixed_reachable_gave_up"]:
        regressed.append("mixed_reachable_gave_up")
        lines.append(f"{'gave_up (reached unbudgeted)':<28} {0:9d} "
                     f"{context['mixed_reachable_gave_up']:9d} {'-':>6}  {'-':>9}  {0:6d}  "
                     "REGRESSED")
    print(f"\nbench-check: {elapsed:.0f} s, 1 bd = {bd_ms:.2f} ms on this machine now; baseline "
          f"from {baseline.get('commit', '-')} ({baseline.get('date', '-')}, 1 bd = "
          f"{baseline.get('bd_ms', float('nan')):.2f} ms)")
    print("\n".join(lines))
    print("context: " + ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}"
                                  for k, v in context.items()))
    if args.update and not args.inject_estimate_sleep_ms:
        write_result("bench_check", {**header, "figures": figures, "context": context,
                                     "seconds": elapsed})
    if args.update:
        if args.inject_estimate_sleep_ms:
            print("not updating the baseline from a run with an injected sleep")
            return 2
        old = baseline.get("figures", {})
        BASELINE.write_text(json.dumps({**header, "context": context, "figures": {
            name: {"value": round(figures[name], 4),
                   "tolerance": old.get(name, {}).get("tolerance", TOLERANCE[name]),
                   "commit": header["commit"]} for name in TOLERANCE}}, indent=2) + "\n")
        print(f"wrote {BASELINE.relative_to(ROOT)}")
        return 0
    if regressed:
        print(f"REGRESSED: {', '.join(regressed)} (worse than the baseline's tolerance; fix it, "
              f"or accept it with `make bench-check UPDATE=1` and the reason in the commit)")
        return 1
    if not baseline:
        print(f"no baseline yet: `make bench-check UPDATE=1` writes {BASELINE.name}")
        return 1
    print("bench-check: every figure within its tolerance")
    return 0


if __name__ == "__main__":
    sys.exit(main())
