"""Benchmark: how fast the Cosserat plant (PyElastica) runs against the clock, for 2 and 3
sections: the plant alone, driven through a sequence of setpoints, and a whole servo experiment
on it through rendered images (plant + render + detection + control). The PCC plant's
experiment speed is printed beside it.

Targets (issue 11): the Cosserat plant at least 1x real time for 2 sections, on one core;
experiments on the PCC plant at least 5x real time. Keeps the figures in
tests/benchmarks/results/plant.json (the README's: `make readme`).
Run: `make bench` (or `python tests/benchmarks/bench_plant.py [--seconds S]`).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from app.config import load_config  # noqa: E402
from app.runs.experiment import run_experiment  # noqa: E402
from core.tendons import lengths_from_arc  # noqa: E402
from drivers.sim.cosserat_params import CosseratParams  # noqa: E402
from drivers.sim.cosserat_plant import CosseratPlant  # noqa: E402
from drivers.sim.pcc_plant import SimRobotParams  # noqa: E402
from tests.benchmarks.machine_unit import BareDetection  # noqa: E402
from tests.benchmarks.result_files import result_header, write_result  # noqa: E402


def setpoints(n: int, count: int, rng) -> list[np.ndarray]:
    """Reachable shapes: mid lengths, moderate bends in random directions."""
    out = []
    for _ in range(count):
        out.append(np.vstack([lengths_from_arc(rng.uniform(0.11, 0.15), rng.uniform(0, 7),
                                               rng.uniform(0, 2 * np.pi), 0.02)
                              for _ in range(n)]))
    return out


def plant_ratio(n: int, seconds: float) -> tuple[float, float]:
    """(simulated / wall seconds, wall ms per simulated 0.1 s period)."""
    world = CosseratPlant(SimRobotParams(sections=n), CosseratParams())
    rng = np.random.default_rng(n)
    targets = setpoints(n, max(1, int(seconds // 4)), rng)
    periods = int(round(seconds / 0.1))
    tic = time.perf_counter()
    for k in range(periods):
        world.set_setpoint(targets[min(k * len(targets) // periods, len(targets) - 1)])
        world.advance_to((k + 1) * 0.1)
    wall = time.perf_counter() - tic
    return seconds / wall, wall / periods * 1e3


def experiment_ratio(scenario: str, plant: str, seconds: float) -> tuple[float, bool, dict]:
    """(speed against real time, converged, the metrics' cycle_ms and sim_ms)."""
    cfg = load_config(ROOT / "static" / "scenarios" / scenario, need_reference=True)
    cfg.sim = dataclasses.replace(cfg.sim, plant=plant)
    cfg.run = dataclasses.replace(cfg.run, duration_s=seconds)
    m = run_experiment(cfg).metrics
    return m["sim_seconds"] / m["wall_seconds"], bool(m["converged"]), \
        {"cycle": m["cycle_ms"], "sim": m["sim_ms"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=30.0, help="simulated seconds per run")
    args = ap.parse_args()
    print(f"Cosserat plant (PyElastica, {CosseratParams().elements_per_section} elements per "
          f"section, dt {CosseratParams().time_step_s:g} s), {args.seconds:g} simulated s")
    result = {"seconds": args.seconds, "plant_alone": {}, "experiments": {}}
    for n in (2, 3):
        ratio, per_period = plant_ratio(n, args.seconds)
        result["plant_alone"][str(n)] = {"x_real_time": ratio, "ms_per_period": per_period}
        print(f"  {n} sections, plant alone: {ratio:5.2f}x real time "
              f"({per_period:.1f} ms per 0.1 s period)  target >= 1x"
              + ("" if n == 3 else ("  MET" if ratio >= 1 else "  NOT MET")))
    for n, scenario in ((2, "two_sections.toml"), (3, "three_sections.toml")):
        for plant in ("cosserat", "pcc"):
            ratio, converged, ms = experiment_ratio(scenario, plant, args.seconds)
            result["experiments"][f"{n}_{plant}"] = {"x_real_time": ratio,
                                                     "converged": converged, **ms}
            target = "  target >= 5x" + ("  MET" if ratio >= 5 else "  NOT MET") \
                if plant == "pcc" else ""
            print(f"  {n} sections, experiment on the {plant} plant: {ratio:5.2f}x real time"
                  f" (converged: {converged}){target}\n      cycle (detect + estimate + "
                  f"control) p50 {ms['cycle']['p50']:.1f} ms p99 {ms['cycle']['p99']:.1f} ms; "
                  f"the world's step (plant + render, outside the cycle) p50 "
                  f"{ms['sim']['p50']:.1f} ms p99 {ms['sim']['p99']:.1f} ms")
    path = write_result("plant", {**result_header(BareDetection().measure()), **result})
    print(f"wrote {path.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
