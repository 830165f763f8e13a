"""Helpers shared by the runs tests."""


METRIC_KEYS = {"converged", "steady_state", "rise_time_s", "settling_time_s", "overshoot_percent",
               "truth", "cycle_ms", "cycles", "markers_lost", "sim_seconds", "wall_seconds"}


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
