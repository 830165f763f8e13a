"""log.csv is streamed: a run killed with SIGKILL keeps every cycle but its last second, in
whole rows; one interrupted with SIGINT or SIGTERM writes all its outputs."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
SCENARIO = ROOT / "static/scenarios/two_sections.toml"


def start_experiment(out: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "app", "experiment", str(SCENARIO), "--out",
                             str(out)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def wait_for_rows(log: Path, rows: int, timeout_s: float = 60.0) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if log.exists() and len(log.read_text().splitlines()) > rows:
            return
        time.sleep(0.1)
    raise AssertionError(f"{log} did not reach {rows} rows")


def test_kill_9_loses_at_most_the_last_second_in_whole_rows(tmp_path):
    proc = start_experiment(tmp_path)
    try:
        wait_for_rows(tmp_path / "log.csv", 20)
        time.sleep(1.5)
        rows_before = len((tmp_path / "log.csv").read_text().splitlines())
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    rows = (tmp_path / "log.csv").read_text().splitlines()
    assert len(rows) >= rows_before
    width = rows[0].count(",")
    assert all(r.count(",") == width for r in rows)       # no half row
    assert json.loads((tmp_path / "config.json").read_text())["robot"]["sections"] == 2


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_experiment_writes_what_it_has(tmp_path, sig):
    proc = start_experiment(tmp_path)
    try:
        wait_for_rows(tmp_path / "log.csv", 20)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1 and "interrupted" in err
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert "interrupted" in metrics["fault"] and metrics["cycles"] >= 20
    rows = (tmp_path / "log.csv").read_text().splitlines()
    assert len(rows) == metrics["cycles"] + 1
    assert (tmp_path / "plot.png").stat().st_size > 0
