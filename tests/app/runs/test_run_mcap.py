"""Every run as MCAP (app.runs.run_mcap): `experiment --out DIR` writes DIR/run.mcap, read back
here with the mcap reader and checked against log.csv, the run's other record."""

import csv
import subprocess

import cv2
import numpy as np
import pytest

from tests.app.runs.conftest import (
    ROOT,
    experiment_command,
    foxglove_live,
    read_run_mcap,
    two_sections_scenario,
)

pytestmark = pytest.mark.sim_clock

SCHEMAS = {"/camera/color": "foxglove.CompressedImage", "/camera/depth": "foxglove.RawImage",
           "/camera/calibration": "foxglove.CameraCalibration",
           "/markers": "foxglove.ImageAnnotations", "/robot/shape": "foxglove.SceneUpdate",
           "/tf": "foxglove.FrameTransforms", "/events": "foxglove.Log"}


def test_an_experiment_writes_run_mcap_with_a_message_per_cycle_as_log_csv_has_it(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.run(experiment_command(two_sections_scenario(tmp_path, 4.0), out),
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "run.mcap" in proc.stdout
    run = read_run_mcap(out / "run.mcap")
    rows = list(csv.DictReader((out / "log.csv").open()))
    for topic, name in SCHEMAS.items():
        assert {s for _, s, _ in run[topic]} == {name}, topic
    assert len(run["/servo"]) == len(rows) == len(run["/camera/color"]) > 30
    for topic, messages in run.items():
        times = [t for t, _, _ in messages]
        assert times == sorted(times), topic
    # The errors as log.csv has them (written there to 3 decimals).
    for (_, _, servo), row in zip(run["/servo"], rows, strict=True):
        assert abs(servo["time_s"] - float(row["time_s"])) < 1e-3
        assert servo["mode"] == row["mode"]
        for k in range(2):
            assert servo["err_px"][k] == pytest.approx(float(row[f"err{k + 1}_px"]), abs=1e-3)
            assert servo["err_mm"][k] == pytest.approx(float(row[f"err{k + 1}_mm"]), abs=1e-3)
    # Simulated time from the fixed epoch: the same sweep writes the same times.
    assert run["/servo"][0][0] == 946_684_800 * 10**9 + round(float(rows[0]["time_s"]) * 1e9)
    _, _, image = run["/camera/color"][-1]
    decoded = cv2.imdecode(np.frombuffer(image.data, np.uint8), cv2.IMREAD_COLOR)
    _, _, calibration = run["/camera/calibration"][0]
    assert decoded.shape == (calibration.height, calibration.width, 3) == (720, 1280, 3)
    assert image.format == "jpeg" and image.frame_id == "camera"
    # What the run is (a dataset's task text: `export lerobot`), then its first mode.
    assert [m.message for _, _, m in run["/events"]][:2] == [
        "episode task: reach the reference shape", "running"]
    # /servo has the estimated arcs, the estimated tendon lengths' shape: [s, kappa, phi].
    last_servo = run["/servo"][-1][2]
    assert np.array(last_servo["estimated_arcs"]).shape == (2, 3)
    assert last_servo["gripper_closed"] is None            # an experiment has no gripper
    # The overlay with every frame: both markers outlined and named, the references as circles,
    # the estimated arcs as a line on the image, all where log.csv puts them.
    assert len(run["/markers"]) == len(run["/camera/color"])
    _, _, overlay = run["/markers"][-1]
    last = rows[-1]
    assert sorted(t.text for t in overlay.texts) == ["id 0", "id 1"]
    centres = [np.mean([[p.x, p.y] for p in a.points], axis=0) for a in overlay.points[:2]]
    for k, centre in enumerate(centres):
        assert np.hypot(centre[0] - float(last[f"u{k + 1}_px"]),
                        centre[1] - float(last[f"v{k + 1}_px"])) < 1.0
    np.testing.assert_allclose(
        [(c.position.x, c.position.y) for c in overlay.circles],
        [(float(last[f"ref_u{k}_px"]), float(last[f"ref_v{k}_px"])) for k in (1, 2)], atol=1e-3)
    arc = np.array([[p.x, p.y] for p in overlay.points[-1].points])
    assert len(arc) > 10 and np.all((arc >= 0) & (arc < [1280, 720]))
    # The shapes in the base frame, a scene a cycle: the estimate follows the simulated robot's
    # true backbone (a few mm), the reference stays put.
    assert len(run["/robot/shape"]) == len(rows)
    tips = {}
    for _, _, scene in run["/robot/shape"][-1:] + run["/robot/shape"][:1]:
        assert all(e.frame_id == "base" for e in scene.entities)
        for e in scene.entities:
            last_point = e.lines[0].points[-1]
            tips.setdefault(e.id, []).append([last_point.x, last_point.y, last_point.z])
    assert set(tips) == {"estimate", "reference", "truth"}
    assert np.linalg.norm(np.subtract(tips["estimate"], tips["truth"]), axis=1).max() < 0.005
    np.testing.assert_array_equal(*tips["reference"])
    # Depth at 2 Hz ([record] depth_hz), the camera's z16 as it came: the markers' depths in it.
    assert len(run["/camera/depth"]) == pytest.approx(float(rows[-1]["time_s"]) * 2, abs=1.5)
    _, _, depth = run["/camera/depth"][-1]
    assert (depth.encoding, depth.width, depth.height, depth.step) == ("16UC1", 1280, 720, 2560)
    z16 = np.frombuffer(depth.data, "<u2").reshape(720, 1280)
    u, v = (int(round(float(rows[-1][f"{c}1_px"]))) for c in "uv")
    near = z16[v - 3:v + 4, u - 3:u + 4]
    assert abs(np.median(near[near > 0]) * 1e-3 - float(rows[-1]["z1_m"])) < 0.02
    tf = run["/tf"][0][2].transforms[0]
    assert (tf.parent_frame_id, tf.child_frame_id) == ("camera", "base")


def test_the_goal_and_the_obstacles_are_in_the_scene_and_the_review_reads_them(tmp_path):
    """A goal behind a box: /robot/shape has the goal a cycle (where the configuration puts it,
    in the base frame) and the box once a second, as its 12 triangles on the box's faces; the
    review's reader gives both back."""
    import dataclasses

    from app.config import load_config
    from app.config.robot_model import model_from_config
    from app.runs.experiment import run_experiment
    from app.runs.recorded_run import RecordedRun
    from core.camera_model import transform_points

    cfg = load_config(ROOT / "static/scenarios/goal_with_obstacle.toml", need_reference=True)
    cfg.run = dataclasses.replace(cfg.run, duration_s=2.5)
    path = tmp_path / "run.mcap"
    run_experiment(cfg, mcap_path=path)
    run = read_run_mcap(path)
    model = model_from_config(cfg)
    goal_base = transform_points(model.base_T_cam, np.array([0.02, 0.02, 0.93]))
    cycles = [scene for _, _, scene in run["/robot/shape"]
              if any(e.id == "estimate" for e in scene.entities)]
    statics = [(t, scene) for t, _, scene in run["/robot/shape"]
               if any(e.id.startswith("obstacle/") for e in scene.entities)]
    assert len(cycles) == len(run["/servo"])
    for scene in cycles:
        (goal,) = [e for e in scene.entities if e.id == "goal"]
        p = goal.spheres[0].pose.position
        np.testing.assert_allclose([p.x, p.y, p.z], goal_base, atol=1e-9)
    # Once a second of the run's 2.5 s, from its first cycle.
    times_s = [(t - statics[0][0]) / 1e9 for t, _ in statics]
    assert statics[0][0] == run["/servo"][0][0]
    np.testing.assert_allclose(times_s, [0.0, 1.0, 2.0], atol=0.06)
    (box,) = statics[0][1].entities
    assert box.id == "obstacle/block" and box.frame_id == "base"
    corners = np.array([[q.x, q.y, q.z] for q in box.triangles[0].points])
    assert len(corners) == 36                               # 12 triangles
    in_camera = transform_points(model.cam_T_base, corners)
    np.testing.assert_allclose(np.abs(in_camera - [0.045, -0.15, 0.95]), 0.015, atol=1e-9)
    with RecordedRun(path) as recorded:
        assert set(recorded.obstacles) == {"block"}
        triangles, _rgb = recorded.obstacles["block"]
        np.testing.assert_allclose(triangles.reshape(-1, 3), corners)
        cycle = recorded.cycle(len(recorded.servo) // 2)
        np.testing.assert_allclose(cycle.goal_base_m, goal_base, atol=1e-9)
        assert {"estimate", "reference", "truth"} <= set(cycle.shapes)


def streamed_servo_messages(path) -> tuple[int, bool]:
    """The /servo messages a streaming reader gets from the start of the file up to where it
    ends (a run killed outright leaves no summary), and whether the file was finished."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Footer, Message
    from mcap.stream_reader import StreamReader

    topics, count, finished = {}, 0, False
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Channel):
                    topics[record.id] = record.topic
                elif isinstance(record, Message):
                    count += topics.get(record.channel_id) == "/servo"
                elif isinstance(record, Footer):
                    finished = True
        except (McapError, EOFError, ValueError):
            pass                           # the last, unfinished chunk
    return count, finished


@pytest.mark.parametrize("signal_name", ["SIGTERM", "SIGKILL"])
def test_a_run_killed_leaves_a_finished_file_with_its_cycles(tmp_path, signal_name):
    import signal
    import time

    from mcap.reader import make_reader

    out = tmp_path / "out"
    run = subprocess.Popen(experiment_command(two_sections_scenario(tmp_path, 600.0), out),
                           cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and (not (out / "log.csv").exists()
                                           or (out / "log.csv").stat().st_size < 200_000):
        time.sleep(0.2)                     # well into the run: several seconds of cycles
    run.send_signal(getattr(signal, signal_name))
    run.communicate(timeout=120)
    count, finished = streamed_servo_messages(out / "run.mcap")
    print(f"{signal_name}: {count} /servo messages streamed, finished: {finished}")
    # SIGTERM: the run closes its recording. SIGKILL: the writer (a process of its own, which
    # outlives the run) finishes the file with every cycle it was handed; log.csv has the
    # cycles of every second but the last (its last row torn), one cycle at most beyond those.
    assert finished
    with open(out / "run.mcap", "rb") as f:           # indexed: its summary reads
        summary = make_reader(f).get_summary()
    servo = next(c.id for c in summary.channels.values() if c.topic == "/servo")
    assert summary.statistics.channel_message_counts[servo] == count > 50
    if signal_name == "SIGKILL":
        rows = (out / "log.csv").read_text().count("\n") - 2     # the header, a torn last row
        print(f"SIGKILL: log.csv has {rows} whole rows")
        assert count >= rows - 1


def test_foxglove_port_serves_the_run_live_to_a_websocket_client(tmp_path):
    """A Foxglove client, as the WebSocket protocol (foxglove.sdk.v1) has it: the channels
    advertised, a subscription to /servo, its messages while the run goes on."""
    import json
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    run = subprocess.Popen(experiment_command(two_sections_scenario(tmp_path, 600.0),
                                              tmp_path / "out", "--foxglove-port", str(port)),
                           cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        channels, raw = foxglove_live(port, "/servo", 5, lambda: run.poll() is None)
    finally:
        run.terminate()
        run.communicate(timeout=60)
    data = [(t, json.loads(payload)) for t, payload in raw]
    assert {"/camera/color", "/markers", "/robot/shape", "/servo", "/events"} <= set(channels)
    assert channels["/camera/color"]["schemaName"] == "foxglove.CompressedImage"
    times = [t for t, _ in data]
    assert times == sorted(times) and all("err_px" in m for _, m in data)


def test_a_taken_foxglove_port_is_refused_by_name(tmp_path):
    import socket

    from app.config import ConfigError, load_config
    from app.config.robot_model import model_from_config
    from app.runs.run_mcap import RunMcap

    model = model_from_config(load_config(None))
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(ConfigError, match=f"--foxglove-port: {port}: .*in use"):
            RunMcap(tmp_path / "run.mcap", model, 0.0, live_port=port)


@pytest.mark.skipif(not __import__("os").path.exists("/dev/full"), reason="no /dev/full here")
def test_a_run_mcap_that_cannot_be_written_is_said_once_and_the_run_exits_1(tmp_path):
    """The disk fills up (run.mcap on /dev/full: every write fails with ENOSPC): the run goes
    on, says why its run.mcap is lost in one line (foxglove-sdk prints one a message), keeps
    log.csv and metrics.json, and exits 1."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "run.mcap").symlink_to("/dev/full")
    proc = subprocess.run(experiment_command(two_sections_scenario(tmp_path, 3.0), out),
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    print(proc.stderr[-2000:])
    assert proc.returncode == 1
    assert "run.mcap: writing failed" in proc.stderr and "No space left" in proc.stderr
    assert proc.stderr.count("error logging message") == 0          # not once a message
    assert (out / "log.csv").stat().st_size > 1000 and (out / "metrics.json").exists()
    assert ", " + str(out / "run.mcap") not in proc.stdout          # not said to be written
