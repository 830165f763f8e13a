"""Helpers shared by the runs tests."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]


METRIC_KEYS = {"converged", "steady_state", "rise_time_s", "settling_time_s", "overshoot_percent",
               "truth", "cycle_ms", "cycles", "markers_lost", "sim_seconds", "wall_seconds"}


def two_sections_scenario(folder: Path, duration_s: float) -> Path:
    """static/scenarios/two_sections.toml run for duration_s, as a scenario file in folder."""
    scenario = folder / "s.toml"
    scenario.write_text((ROOT / "static/scenarios/two_sections.toml").read_text()
                        + f"\n[run]\nduration_s = {duration_s}\n")
    return scenario


def experiment_command(scenario: Path, out: Path, *extra: str) -> list[str]:
    """`python -m app experiment SCENARIO --out OUT ...`, to run from ROOT."""
    return [sys.executable, "-m", "app", "experiment", str(scenario), "--out", str(out), *extra]


def read_run_mcap(path):
    """run.mcap read back with the mcap reader (independent of foxglove-sdk, which wrote it):
    {topic: [(log_time_ns, schema name, message)]}, the message decoded from protobuf, or the
    parsed JSON for /servo."""
    import json

    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    out: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(
                topics=["/camera/color", "/camera/depth", "/camera/calibration", "/markers",
                        "/robot/shape", "/tf", "/events"]):
            out.setdefault(channel.topic, []).append((message.log_time, schema.name, decoded))
        f.seek(0)
        for _schema, channel, message in make_reader(f).iter_messages(topics=["/servo"]):
            assert channel.message_encoding == "json"
            out.setdefault("/servo", []).append(
                (message.log_time, None, json.loads(message.data)))
    return out


def foxglove_live(port: int, topic: str, count: int, alive, timeout_s: float = 60.0,
                  path: str = "", subscribed=None, until=None):
    """A Foxglove client, as the WebSocket protocol (subprotocol foxglove.sdk.v1) has it:
    connect to ws://127.0.0.1:port + path (retrying while alive() and the server is not up yet),
    take the advertised channels, subscribe to topic and collect count of its messages (or, with
    until, messages until until(payloads so far) is true). Returns (the channels by topic,
    [(log time ns, payload bytes)]). subscribed: a threading.Event set once the subscription is
    sent."""
    import json
    import struct
    import time

    from websockets.sync.client import connect

    deadline = time.monotonic() + timeout_s
    while True:
        try:
            ws = connect(f"ws://127.0.0.1:{port}{path}", subprotocols=["foxglove.sdk.v1"],
                         open_timeout=2)
            break
        except OSError:
            assert time.monotonic() < deadline and alive(), "no Foxglove server came up"
            time.sleep(0.2)
    channels, data = {}, []
    with ws:
        while not (until(data) if until is not None else len(data) >= count):
            message = ws.recv(timeout=30)
            if isinstance(message, str):
                op = json.loads(message)
                if op["op"] == "advertise":
                    channels.update({c["topic"]: c for c in op["channels"]})
                    if topic in channels and not data:
                        ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                            {"id": 7, "channelId": channels[topic]["id"]}]}))
                        if subscribed is not None:
                            subscribed.set()
            elif message[0] == 1:                           # message data
                subscription, log_time = struct.unpack_from("<IQ", message, 1)
                assert subscription == 7
                data.append((log_time, bytes(message[13:])))
    return channels, data


def record_faulting_run(path, running_cycles: int = 30, covered_cycles: int = 13):
    """A run.mcap of the loop on the simulated devices and clock (10 Hz): servoing to a
    reference for running_cycles, then the camera covered (grey frames, no marker) until the
    loop faults (1 s) and beyond. Returns the records, as the loop gave them."""
    import numpy as np

    from app.config.record import RecordConfig
    from app.runs.run_mcap import RunMcap
    from tests.app.control.conftest import make_loop

    loop, clock, dev, ref = make_loop()
    recording = RunMcap.for_loop(path, loop.model, RecordConfig(), clock)
    recording.set_scene(loop.model.bend_from_lengths(
        np.array([[0.12, 0.16, 0.15], [0.16, 0.12, 0.14]])))
    real_read = dev.camera.read
    covered = {"on": False}

    def read(timeout):
        frame = real_read(timeout)
        if covered["on"] and frame is not None:
            frame.color_bgr[:, :] = 128
        return frame

    dev.camera.read = read
    loop.submit("set_reference", ref)
    loop.submit("start")
    records = []
    try:
        for k in range(running_cycles + covered_cycles):
            covered["on"] = k >= running_cycles
            clock.sleep_until(k * loop.settings.period_s)
            rec = loop.step()
            records.append(rec)
            recording.add(rec, dev.plant.backbone(0.01).points_m)
    finally:
        recording.close()
    return records


def identify_report(capsys, *args) -> dict:
    """`python -m app identify ARGS... --json`'s report (it exits 0)."""
    import json

    from app.cli.main import main

    capsys.readouterr()
    assert main(["identify", *map(str, args), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def predicted_tips_m(robot: Path, data: Path, out: Path):
    """The tips (R, 3) m that `identify --robot ROBOT --predict DATA --out OUT` writes."""
    import csv

    import numpy as np

    from app.cli.main import main

    assert main(["identify", "--robot", str(robot), "--predict", str(data), "--out",
                 str(out)]) == 0
    with open(out) as f:
        return np.array([[float(r[c]) for c in ("tip_x", "tip_y", "tip_z")]
                         for r in csv.DictReader(f)]) * 1e-3
