"""The digital twin on three benches: `make bench-twin`.

`experiment` on static/robots/twin_two_sections.toml (the default reference, the real driver
through the real SDK on the emulated bench, on the wall clock) on a realistic bench (1 Mbps,
return delay 500 us, latency timer 1 ms), a slow one (57600 baud, the FTDI default 16 ms) and a
noisy one (1 garbled reply byte in 5,000, 1 lost reply in 500) for 60 s. Prints, per bench:
converged, fault, settling time, the true tip error, the bus errors and the cycles whose read
failed, the cycle time; exits 1 if a run did not converge or faulted, or a goal passed the
physical stops.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from app.runs.experiment import run_experiment  # noqa: E402
from tests.app.devices.twin_setup import twin_config  # noqa: E402

BENCHES = {
    "realistic": ({}, 30.0),
    "slow": ({"baudrate": 57600, "latency_timer_ms": 16.0}, 30.0),
    "noisy": ({"garble_rate": 1 / 5000, "loss_rate": 1 / 500}, 60.0),
}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--bench", choices=sorted(BENCHES), action="append")
    args = parser.parse_args()
    broken = 0
    print(f"{'bench':>9} | converged | fault | settling s | true tip mm | bus errors | "
          "reads failed | cycle p50 / p99 ms | goals past the stops")
    for name in args.bench or list(BENCHES):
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
        broken += (not m["converged"]) or bool(result.fault) or violations > 0
    return 1 if broken else 0


if __name__ == "__main__":
    sys.exit(main())
