"""`python -m app`: serves on 127.0.0.1, refuses a port in use and a bad config (status 2)."""

import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]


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


def test_port_in_use_on_the_other_loopback_family_is_an_error():
    with socket.socket(socket.AF_INET6) as taken:
        taken.bind(("::1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        proc = subprocess.run([sys.executable, "-m", "app", "--port", str(port)], cwd=ROOT,
                              capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "::1" in proc.stderr and "not free" in proc.stderr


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


def test_sigterm_during_a_recorded_run_leaves_readable_files_and_the_robot_held(tmp_path):
    import json

    import cv2

    from core.camera_model import Intrinsics
    from tests.app.ui.browser import PAGE_MS, H, W, browser_page, screen_point_of_pixel

    port = free_port()
    config = tmp_path / "robot.toml"
    config.write_text(f'[app]\nfiles_folder = "{tmp_path}"\n')
    proc = subprocess.Popen([sys.executable, "-m", "app", "--port", str(port), "--config",
                             str(config), "--record", "rec"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        lines = []
        while not any(line.startswith("recording to") for line in lines):
            line = proc.stdout.readline()
            assert line, proc.stderr.read()
            lines.append(line)
        folder = Path(lines[-1].split("recording to", 1)[1].strip())
        with browser_page(f"http://127.0.0.1:{port}", W, H) as page:
            page.get_by_text("markers seen: 2 / 2").first.wait_for(timeout=PAGE_MS)
            page.get_by_role("button", name="Take control").click()
            page.get_by_text("operator: client").first.wait_for(timeout=PAGE_MS)
            time.sleep(1.0)
            page.mouse.click(*screen_point_of_pixel(700, 430, Intrinsics(), W, H))
            page.get_by_text("Preview ready").wait_for(timeout=PAGE_MS)
            page.get_by_role("button", name="Start").click()
            page.get_by_text("mode: running").first.wait_for(timeout=PAGE_MS)
            time.sleep(3.0)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert "the robot holds" in out
    metrics = json.loads((folder / "metrics.json").read_text())
    assert metrics["cycles"] > 20
    rows = (folder / "log.csv").read_text().splitlines()
    assert rows[0].startswith("time_s,mode") and len(rows) > 20
    assert any(",running," in r for r in rows) and rows[-1].count(",") == rows[0].count(",")
    video = cv2.VideoCapture(str(folder / "video.mp4"))
    ok, frame = video.read()
    assert ok and frame.shape[0] > 0 and int(video.get(cv2.CAP_PROP_FRAME_COUNT)) > 10
    # run.mcap: finished and indexed (its summary reads), every cycle of log.csv in it.
    from mcap.reader import make_reader

    with open(folder / "run.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    servo = next(c.id for c in summary.channels.values() if c.topic == "/servo")
    assert summary.statistics.channel_message_counts[servo] == len(rows) - 1



def _with_children(pid: int) -> list[int]:
    """pid and every process below it (the app's run.mcap writer serves the live view)."""
    family, todo = [], [pid]
    while todo:
        p = todo.pop()
        family.append(p)
        for task in Path(f"/proc/{p}/task").glob("*/children"):
            try:
                todo += [int(c) for c in task.read_text().split()]
            except OSError:
                pass
    return family


def listening_sockets(pid: int) -> set[tuple[str, int]]:
    """The (IPv4 address, port) pairs that process pid and its children listen on
    (/proc/net/tcp, their fds)."""
    import ipaddress
    import os

    inodes = set()
    for p in _with_children(pid):
        try:
            fds = os.listdir(f"/proc/{p}/fd")
        except OSError:
            continue
        for fd in fds:
            try:
                target = os.readlink(f"/proc/{p}/fd/{fd}")
            except OSError:
                continue
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    out = set()
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        fields = line.split()
        address, port_hex = fields[1].split(":")
        if fields[3] == "0A" and fields[9] in inodes:                 # 0A: LISTEN
            out.add((str(ipaddress.IPv4Address(int(address, 16).to_bytes(4, "little"))),
                     int(port_hex, 16)))
    return out


@pytest.mark.parametrize("host", ["127.0.0.1", "0.0.0.0"])
def test_the_app_serves_its_topics_live_to_foxglove_behind_its_token_beyond_loopback(tmp_path,
                                                                                    host):
    """--foxglove-port: a Foxglove client sees the app's channels and its cycles while the robot
    idles, and the operator's actions in /events would come the same way. On loopback (the
    default) foxglove-sdk's server is on the port; with the app served beyond loopback (--host
    0.0.0.0) the live view is too, behind the app's token: refused without it; the SDK's own
    server (no token) then listens on loopback only."""
    import json
    import re

    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    from tests.app.runs.conftest import foxglove_live

    port, live = free_port(), free_port()
    config = tmp_path / "robot.toml"
    config.write_text(f'[app]\nfiles_folder = "{tmp_path}"\n')
    proc = subprocess.Popen([sys.executable, "-m", "app", "--port", str(port), "--config",
                             str(config), "--foxglove-port", str(live), "--host", host],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    lines = []
    try:
        while not any("live in Foxglove" in line for line in lines):
            line = proc.stdout.readline()
            assert line, "".join(lines)
            lines.append(line)
        if host == "127.0.0.1":
            assert f"live in Foxglove: ws://127.0.0.1:{live}\n" in lines
            path = ""
        else:
            token = re.search(r"live in Foxglove: ws://0\.0\.0\.0:\d+/\?token=(\S+)",
                              "".join(lines)).group(1)
            for wrong in ("", "/?token=wrong"):
                with pytest.raises(InvalidStatus, match="403"):
                    connect(f"ws://127.0.0.1:{live}{wrong}",
                            subprotocols=["foxglove.sdk.v1"], open_timeout=5)
            path = f"/?token={token}"
        channels, raw = foxglove_live(live, "/servo", 5, lambda: proc.poll() is None,
                                      path=path)
        listening = listening_sockets(proc.pid)
    finally:
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=60)
    out = "".join(lines) + out
    if host == "127.0.0.1":
        assert listening == {(host, port), (host, live)}
    else:
        beyond = {p for address, p in listening if address != "127.0.0.1"}
        assert beyond == {port, live} and len(listening) == 3, listening  # the SDK's: loopback
    assert {"/camera/color", "/markers", "/robot/shape", "/servo", "/events"} <= set(channels)
    messages = [json.loads(payload) for _, payload in raw]
    assert all(m["mode"] == "idle" for m in messages)
    assert proc.returncode == 0, out
