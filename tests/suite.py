"""The whole test suite in two pytest processes at once (what `make test` runs).

The timed tests (browsers, the app on the wall clock, serial buses on a pty, the control thread)
run in the foreground at normal priority; the tests marked `sim_clock` (math, simulated-clock runs:
nothing in them depends on how long anything takes) run beside them at nice 15, one worker a core,
so that they use the cores the timed tests leave idle (most of a browser test is waiting for
Chromium) and yield at once when a timed test needs one. Serially the suite took 16-19 min on a
2-core machine.

    python -m tests.suite [pytest arguments...]     # e.g. -x, -k stop

Plain `pytest` still runs everything, in one process.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BACKGROUND_NICE = 15


def main(argv: list[str]) -> int:
    start = time.monotonic()
    pytest = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *argv]
    # One folder, emptied at each start (pytest empties a --basetemp itself): the last run's
    # tmp_path folders stay for a look, and runs do not pile up.
    tmp = Path(tempfile.gettempdir()) / "shapeservo-suite"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    with open(tmp / "sim_clock.log", "w+") as log:
        # One worker a core (pytest-xdist), a file each at a time (module fixtures, PyElastica's
        # JIT compile once a worker): the timed tests leave cores idle in bits, and once they
        # end the sim_clock tests have every core, where one process could use just one.
        workers = ["-n", str(os.cpu_count() or 1), "--dist", "loadfile"]
        background = subprocess.Popen(
            [*pytest, "-m", "sim_clock", *workers, f"--basetemp={tmp / 'sim_clock'}"], cwd=ROOT,
            stdout=log, stderr=subprocess.STDOUT, preexec_fn=lambda: os.nice(BACKGROUND_NICE))
        try:
            print("timed tests (foreground):", flush=True)
            timed = subprocess.call([*pytest, "-m", "not sim_clock",
                                     f"--basetemp={tmp / 'timed'}"], cwd=ROOT)
            sim_clock = background.wait()
        except KeyboardInterrupt:
            background.terminate()
            background.wait()
            raise
        log.seek(0)
        print(f"\nsim_clock tests (beside them, at nice {BACKGROUND_NICE}):")
        print(log.read(), end="", flush=True)
    minutes, seconds = divmod(time.monotonic() - start, 60)
    print(f"\nsuite: timed tests exit {timed}, sim_clock tests exit {sim_clock}; "
          f"{int(minutes)} min {seconds:.0f} s")
    # Exit 5 (nothing collected) is a failure too: a marker that selects nothing is a mistake.
    return 0 if timed == 0 and sim_clock == 0 else max(timed, sim_clock)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
