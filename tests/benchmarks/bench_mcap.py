"""Benchmark: run.mcap's size and reading it back. A simulated experiment of a minute
(two_sections, 1280 x 720, JPEG quality 80) at 10 Hz and 30 Hz, with the default depth (2 Hz)
and without (depth_hz = 0, what compare and paper write): MB a minute; then the review's reader
on the 10 Hz file with depth: the time to open it, the memory it holds, the time a cycle costs.

The README's sizes (issue 19) are these figures.
Run: `make bench` (or `python tests/benchmarks/bench_mcap.py [--seconds S]`).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from app.config import load_config  # noqa: E402
from app.runs.experiment import run_experiment  # noqa: E402
from app.runs.recorded_run import RecordedRun  # noqa: E402


def record(folder: Path, rate_hz: float, depth_hz: float, seconds: float) -> Path:
    cfg = load_config(ROOT / "static/scenarios/two_sections.toml", need_reference=True)
    cfg = dataclasses.replace(
        cfg, run=dataclasses.replace(cfg.run, duration_s=seconds),
        controller=dataclasses.replace(cfg.controller, rate_hz=rate_hz),
        record=dataclasses.replace(cfg.record, depth_hz=depth_hz))
    path = folder / f"run_{rate_hz:g}hz_depth{depth_hz:g}.mcap"
    run_experiment(cfg, mcap_path=path)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        print(f"run.mcap, {args.seconds:g} s simulated, 1280 x 720, JPEG quality 80:")
        paths = {}
        for rate in (10.0, 30.0):
            for depth in (2.0, 0.0):
                paths[rate, depth] = path = record(folder, rate, depth, args.seconds)
                mb_per_min = path.stat().st_size / 1e6 * 60.0 / args.seconds
                print(f"  {rate:4.0f} Hz, depth {'at 2 Hz' if depth else 'none':7}: "
                      f"{mb_per_min:6.1f} MB a minute", flush=True)
        path = paths[10.0, 2.0]
        tracemalloc.start()
        t0 = time.perf_counter()
        run = RecordedRun(path)
        open_s = time.perf_counter() - t0
        held_mb = tracemalloc.get_traced_memory()[0] / 1e6
        tracemalloc.stop()
        with run:
            k = len(run.servo)
            t0 = time.perf_counter()
            for i in range(0, k, max(1, k // 50)):
                run.cycle(i)
            per_cycle_ms = (time.perf_counter() - t0) * 1e3 / len(range(0, k, max(1, k // 50)))
        print(f"review's reader on the 10 Hz file with depth ({path.stat().st_size / 1e6:.0f} "
              f"MB, {k} cycles): opened in {open_s:.2f} s holding {held_mb:.1f} MB; a cycle "
              f"read in {per_cycle_ms:.1f} ms")


if __name__ == "__main__":
    main()
