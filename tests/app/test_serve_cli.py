"""`python -m app`: serves on 127.0.0.1, refuses a port in use and a bad config (status 2)."""

import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_port_in_use_is_an_error():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        proc = subprocess.run([sys.executable, "-m", "app", "--port", str(port)], cwd=ROOT,
                              capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "not free" in proc.stderr


def test_bad_config_names_the_key(tmp_path):
    bad = tmp_path / "robot.toml"
    bad.write_text("[devices]\ncamera = \"realsense\"\n")
    proc = subprocess.run([sys.executable, "-m", "app", "--config", str(bad)], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "devices.camera" in proc.stderr
    bad.write_text("[robot]\nsectoins = 2\n")
    proc = subprocess.run([sys.executable, "-m", "app", "--config", str(bad)], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "robot.sectoins" in proc.stderr


def test_serves_on_localhost_and_quits_on_ctrl_c():
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "app", "--port", str(port), "--config",
                             str(ROOT / "static/robots/three_sections.toml")], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        end = time.monotonic() + 60
        line = ""
        while time.monotonic() < end and "shapeservo: open" not in line:
            line = proc.stdout.readline()
        assert f"http://127.0.0.1:{port}" in line
        with socket.create_connection(("127.0.0.1", port), timeout=5):
            pass
    finally:
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
