"""The benchmarks' result files: tests/benchmarks/results/NAME.json, each with the commit it was
measured on, the date, the machine and the bd of its run (tests/benchmarks/machine_unit.py)
beside its figures. `make readme` writes the README's measured tables from them
(tests/benchmarks/readme_tables.py), so that no figure in the README is typed by hand."""

from __future__ import annotations

import datetime
import json
import os
import platform
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RESULTS = Path(__file__).with_name("results")


def commit() -> str:
    """The short commit of the tree measured, with "+changes" when it has uncommitted ones."""
    def git(*args):
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                              timeout=30).stdout.strip()
    try:
        head = git("rev-parse", "--short", "HEAD") or "unknown"
        # The results themselves are no change to the code measured.
        dirty = git("status", "--porcelain", "--untracked-files=no", "--", "app", "core",
                    "drivers", "tests", ":(exclude)tests/benchmarks/results")
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head + ("+changes" if dirty else "")


def machine() -> str:
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores, {platform.system()} {platform.release()}"


def result_header(bd_ms: float) -> dict:
    return {"commit": commit(), "date": datetime.date.today().isoformat(),
            "machine": machine(), "bd_ms": round(float(bd_ms), 4)}


def write_result(name: str, result: dict) -> Path:
    """Write tests/benchmarks/results/NAME.json (a header first: result_header)."""
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / f"{name}.json"
    path.write_text(json.dumps(result, indent=2, default=float) + "\n")
    return path


def read_result(name: str) -> dict:
    return json.loads((RESULTS / f"{name}.json").read_text())
