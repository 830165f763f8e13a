"""A LeRobot v3 dataset read back with pyarrow and PyAV only, by the format's published layout
(lerobot 0.4.x: meta/info.json, meta/tasks.parquet, meta/episodes/*/*.parquet,
data/*/*.parquet, videos/<key>/*/*.mp4): independent of app.runs.lerobot_dataset, which wrote
it. And the recorded run it came from, read with the mcap reader."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np


@dataclass
class ReadDataset:
    info: dict
    stats: dict
    tasks: dict              # task_index -> text
    episodes: list[dict]     # a row each, in episode order
    data: dict               # column -> (F, ...) array, in index order
    video: list              # (time s, RGB (H/2, W/2, 3)) of every frame of the key's files


def read_dataset(root: Path, video_key: str = "observation.images.color") -> ReadDataset:
    import av
    import pyarrow.parquet as pq

    root = Path(root)
    info = json.loads((root / "meta/info.json").read_text())
    stats = json.loads((root / "meta/stats.json").read_text())
    tasks_table = pq.read_table(root / "meta/tasks.parquet").to_pydict()
    tasks = dict(zip(tasks_table["task_index"], tasks_table["task"], strict=True))
    episodes = []
    for path in sorted((root / "meta/episodes").glob("*/*.parquet")):
        episodes += pq.read_table(path).to_pylist()
    data: dict = {}
    for path in sorted((root / "data").glob("*/*.parquet")):
        for name, values in pq.read_table(path).to_pydict().items():
            data.setdefault(name, []).extend(values)
    data = {k: np.array(v) for k, v in data.items()}
    video = []
    for path in sorted((root / "videos" / video_key).glob("*/*.mp4")):
        with av.open(str(path)) as container:
            for frame in container.decode(video=0):
                # At half size (area-averaged): the comparison's cost is the decoding.
                video.append((float(frame.pts * frame.time_base), frame.to_ndarray(
                    format="rgb24", width=frame.width // 2, height=frame.height // 2,
                    interpolation="AREA")))
    return ReadDataset(info, stats, tasks, episodes, data, video)


def recorded_cycles(mcap_path: Path) -> tuple[list[dict], list[np.ndarray]]:
    """A run.mcap's /servo messages and the RGB frame of each at half size (JPEG's own reduced
    decoding; a cycle without one: None), paired by log time, read with the mcap reader."""
    from tests.app.runs.conftest import read_run_mcap

    run = read_run_mcap(mcap_path)
    images = {t: m.data for t, _s, m in run.get("/camera/color", [])}
    servo, rgb = [], []
    for t, _s, msg in run["/servo"]:
        servo.append(msg)
        jpeg = images.get(t)
        rgb.append(None if jpeg is None else cv2.cvtColor(
            cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_REDUCED_COLOR_2),
            cv2.COLOR_BGR2RGB))
    return servo, rgb


def assert_episode_is_the_run(ds: ReadDataset, episode: int, mcap_path: Path,
                              gripper: bool) -> None:
    """The episode's frames are the run's cycles: as many; the actions its commanded tendon
    lengths; the states its measured lengths and estimated arcs; the video frames its camera
    frames (within H.264's loss: a mean absolute difference under 4 of 255, at half size)."""
    servo, rgb = recorded_cycles(mcap_path)
    row = ds.episodes[episode]
    lo, hi = row["dataset_from_index"], row["dataset_to_index"]
    assert row["episode_index"] == episode and row["length"] == hi - lo == len(servo)
    mine = ds.data["episode_index"] == episode
    assert np.flatnonzero(mine).tolist() == list(range(lo, hi))
    np.testing.assert_array_equal(ds.data["frame_index"][mine], np.arange(hi - lo))
    fps = ds.info["fps"]
    np.testing.assert_allclose(ds.data["timestamp"][mine], np.arange(hi - lo) / fps, atol=1e-6)
    tendons = np.array([np.ravel(m["setpoint_m"]) for m in servo])
    measured = np.array([np.ravel(m["measured_m"] if m["measured_m"] is not None
                                  else m["setpoint_m"]) for m in servo], float)
    arcs = np.array([np.ravel(m["estimated_arcs"]) for m in servo])
    state, action = ds.data["observation.state"][mine], ds.data["action"][mine]
    n = tendons.shape[1]
    np.testing.assert_allclose(action[:, :n], tendons, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(state[:, :n], measured, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(state[:, n:n + arcs.shape[1]], arcs, rtol=1e-5, atol=1e-6)
    closed = np.array([bool(m.get("gripper_closed")) for m in servo], float)
    if gripper:
        np.testing.assert_array_equal(state[:, -1], closed)
        np.testing.assert_array_equal(action[:-1, -1], closed[1:])    # the next cycle's
    start = row["videos/observation.images.color/from_timestamp"]
    assert row["videos/observation.images.color/to_timestamp"] == pytest_approx(
        start + (hi - lo) / fps)
    times = np.array([t for t, _ in ds.video])
    frames = []
    for k in range(len(rgb)):
        at = np.flatnonzero(np.abs(times - (start + k / fps)) < 1e-4)
        assert len(at) == 1, (k, start + k / fps)
        frames.append(ds.video[at[0]][1].astype(np.int16))
    # A cycle without a camera frame shows the last one (the first ones, the first there is).
    held = [next(i for i in rgb if i is not None)]
    for image in rgb:
        held.append(held[-1] if image is None else image)
    images = [i.astype(np.int16) for i in held[1:]]

    def diff(k: int, j: int) -> float:
        return float(np.abs(frames[k] - images[j]).mean())

    own = [diff(k, k) for k in range(len(frames))]
    assert max(own) < 4.0, (episode, int(np.argmax(own)), max(own))
    # Each frame is its own cycle's, not a neighbour's: the camera's noise and the robot's
    # motion make a frame one cycle off differ more, over the episode (measured: 13-30 %).
    inner = range(1, len(frames) - 1)
    for shift in (-1, 1):
        off = np.mean([diff(k, k + shift) for k in inner])
        assert np.mean([own[k] for k in inner]) < 0.95 * off, (episode, shift, off)

def pytest_approx(value):
    import pytest

    return pytest.approx(value, abs=1e-9)
