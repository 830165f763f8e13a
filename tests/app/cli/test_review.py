"""`python -m app review DIR/run.mcap`: serves the recording read-only on 127.0.0.1; refuses what
is not a run and every option that would open a device."""

import contextlib
import io
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from app.cli.main import main
from tests.app.cli.test_serve import free_port
from tests.app.runs.conftest import record_faulting_run

ROOT = Path(__file__).resolve().parents[3]


def review(*argv) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        status = main(list(argv))
    return status, err.getvalue()


@pytest.mark.parametrize("option", [["--config", "static/robots/twin_two_sections.toml"],
                                    ["--record", "out"], ["--foxglove-port", "8765"],
                                    ["--task", "static/tasks/pouring.toml"]])
def test_an_option_that_would_open_a_device_is_refused(tmp_path, option):
    status, err = review(*option, "review", str(tmp_path / "run.mcap"))
    assert status == 2 and option[0] in err and "drives no device" in err


def test_what_is_not_a_recording_is_refused_by_name(tmp_path):
    status, err = review("review", str(tmp_path / "missing.mcap"))
    assert status == 2 and "missing.mcap: no such file" in err
    status, err = review("review", str(tmp_path))          # a folder without a run.mcap
    assert status == 2 and "run.mcap: no such file" in err


def test_review_serves_a_recorded_run_on_loopback_and_quits_on_ctrl_c(tmp_path):
    record_faulting_run(tmp_path / "run.mcap", running_cycles=5, covered_cycles=12)
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "app", "review", str(tmp_path), "--port",
                             str(port)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        out = []
        end = time.monotonic() + 60
        while time.monotonic() < end and not any("open http" in line for line in out):
            out.append(proc.stdout.readline())
        assert f"open http://127.0.0.1:{port} in a browser (read-only)" in out[-1], out
        assert "17 cycles over 1.6 s, 3 events" in "".join(out)
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as page:
            assert page.status == 200
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0
    finally:
        proc.kill()
        proc.wait()
