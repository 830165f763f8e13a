"""Benchmark: servo on the identified model against the drawn one, on the digital twin (issue
33): static/robots/twin_niti_three_sections.toml, the NiTi robot behind nine emulated Dynamixel
servos, its simulated robot's tendons 10 % further out than drawn ([sim] tendon_radius_error),
each with its slack.

1. Training: --train sampled references run on the twin with the drawn model, recorded
   (run.mcap: where the servos were, the true tips).
2. `identify` fits the drawn file to those runs: FITTED.toml.
3. The same --references sampled references (as arcs: the same shape whatever the model's
   tendon map), each run twice on the same twin: with the drawn model, and with the fitted
   file, whose [sim] tendon_radius_error is set so that its simulated robot is the same one
   (the drawn radius x 1.10 over the fitted radius, less one).
Prints each model's convergence, settling time, steady state and true tip error; writes
tests/benchmarks/results/identified_model.json. The twin runs on the wall clock (a reference
takes its --duration-s). Run: `make bench` (or `python tests/benchmarks/bench_identified_model.py`).
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from app.config import load_config  # noqa: E402
from app.config.reference import ArcSpec, ReferenceConfig  # noqa: E402
from app.config.robot_model import model_from_config  # noqa: E402
from app.config.schema import validate  # noqa: E402
from app.runs.experiment import run_experiment  # noqa: E402
from app.runs.robot_identification import identify  # noqa: E402
from core.pcc import arc_from_bend  # noqa: E402
from core.reference_sampler import ReferenceSpace, sample_reference  # noqa: E402
from tests.benchmarks.machine_unit import bare_detection_ms  # noqa: E402
from tests.benchmarks.result_files import result_header, write_result  # noqa: E402

TWIN = ROOT / "static" / "robots" / "twin_niti_three_sections.toml"


def with_reference(cfg, bend, duration_s: float, seed: int):
    s, kappa, phi = arc_from_bend(bend)
    arcs = [ArcSpec(float(a), float(k), float(np.rad2deg(p))) for a, k, p in zip(
        s, kappa, phi, strict=True)]
    return validate(dataclasses.replace(
        cfg, reference=ReferenceConfig(arcs=arcs),
        run=dataclasses.replace(cfg.run, duration_s=duration_s),
        sim=dataclasses.replace(cfg.sim, seed=seed)), need_reference=True)


def summary(metrics: list[dict]) -> dict:
    converged = [m for m in metrics if m["converged"]]
    settle = [m["settling_time_s"]["relaxed"] for m in converged
              if m["settling_time_s"]["relaxed"] is not None]
    out = {"references": len(metrics), "converged": len(converged),
           "settling_s": float(np.mean(settle)) if settle else None,
           "tip_mean_mm": float(np.mean([m["truth"]["tip_error_mm"] for m in metrics]))}
    for key in ("task_px", "task_mm", "config_px", "config_mm"):
        out[key] = float(np.mean([m["steady_state"][key] for m in metrics]))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--train", type=int, default=3)
    ap.add_argument("--references", type=int, default=5)
    ap.add_argument("--duration-s", type=float, default=12.0)
    args = ap.parse_args()
    drawn = load_config(TWIN)
    space = ReferenceSpace(model_from_config(drawn))
    rng = np.random.default_rng(3300)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        # The fitted file beside copies of the drawn one's files (its calibration's path is
        # relative to it).
        for name in (TWIN.name, "twin_tendons_niti.toml"):
            shutil.copy(TWIN.parent / name, folder / name)
        runs = []
        for i in range(args.train):
            cfg = with_reference(drawn, sample_reference(rng, space)[1], args.duration_s, i)
            (folder / f"train_{i}").mkdir()
            run_experiment(cfg, mcap_path=folder / f"train_{i}" / "run.mcap")
            runs.append(folder / f"train_{i}")
        fitted_path = folder / "FITTED.toml"
        report = identify(folder / TWIN.name, runs, fitted_path)
        fitted = load_config(fitted_path)
        radius = {"drawn": drawn.robot.tendon_radius_m,
                  "fitted": fitted.robot.section[0].tendon_radius_m}
        true_radius = radius["drawn"] * (1 + drawn.sim.tendon_radius_error)
        fitted = dataclasses.replace(fitted, sim=dataclasses.replace(
            fitted.sim, tendon_radius_error=true_radius / radius["fitted"] - 1))
        print(f"identified from {args.train} twin runs: radius {radius['fitted'] * 1e3:.3f} mm "
              f"(the twin's {true_radius * 1e3:.3f}, drawn {radius['drawn'] * 1e3:.3f}); held out "
              f"{report['holdout']['rms_mm']:.3f} mm rms")
        results = {"drawn": [], "identified": []}
        for i in range(args.references):
            bend = sample_reference(rng, space)[1]
            for name, base in (("drawn", drawn), ("identified", fitted)):
                m = run_experiment(with_reference(base, bend, args.duration_s, 100 + i)).metrics
                results[name].append(m)
                settle = m["settling_time_s"]["relaxed"]
                print(f"  reference {i}, {name:>10}: converged {m['converged']}, settling "
                      f"{'-' if settle is None else f'{settle:.1f} s'}, task "
                      f"{m['steady_state']['task_px']:.2f} px / "
                      f"{m['steady_state']['task_mm']:.2f} mm, true tip "
                      f"{m['truth']['tip_error_mm']:.2f} mm")
    out = {name: summary(ms) for name, ms in results.items()}
    for name, x in out.items():
        settle = "-" if x["settling_s"] is None else f"{x['settling_s']:.1f} s"
        print(f"{name:>10}: converged {x['converged']}/{x['references']}, settling (relaxed) "
              f"{settle}, task {x['task_px']:.2f} px / {x['task_mm']:.2f} mm, "
              f"configuration {x['config_px']:.2f} px / {x['config_mm']:.2f} mm, true tip "
              f"{x['tip_mean_mm']:.2f} mm")
    wall = time.perf_counter() - t0
    path = write_result("identified_model", {
        **result_header(bare_detection_ms(frames=10)), **out,
        "identified_radius_m": radius["fitted"], "true_radius_m": true_radius,
        "drawn_radius_m": radius["drawn"], "train_runs": args.train,
        "duration_s": args.duration_s, "wall_s": wall})
    print(f"wall {wall:.0f} s; wrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
