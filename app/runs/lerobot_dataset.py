"""A LeRobot dataset, format v3.0, written without torch or lerobot (pyarrow and PyAV only).

The layout is lerobot 0.4.x's (lerobot.datasets.utils, video_utils, compute_stats), which
`LeRobotDataset(repo_id, root=DATASET_DIR, video_backend="pyav")` reads from its folder:

  meta/info.json                      codebase_version "v3.0", fps, the features and their names,
                                      totals, the path templates below
  meta/stats.json                     every feature's min, max, mean, std, count, q01 ... q99
                                      over the dataset (an image's per channel, in [0, 1])
  meta/tasks.parquet                  the task texts (the index) and their task_index
  meta/episodes/chunk-000/file-000.parquet
                                      an episode a row: its tasks, length, where its rows and
                                      its video lie (from_timestamp, to_timestamp) and its stats
  data/chunk-000/file-000.parquet     a frame a row: the features, timestamp, frame_index,
                                      episode_index, index, task_index
  videos/<key>/chunk-000/file-000.mp4 every episode's frames one after another (H.264 in
                                      yuv420p, one of lerobot's encodings)

Why our own writer: lerobot's needs torch (lerobot issue 3950 asks for one without it). A
frame's timestamp is frame_index / fps, as lerobot writes it and its reader expects (it looks a
frame up in the video by that time, within 1e-4 s); episodes are one after another in the one
video, so an episode's frames start at its from_timestamp.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

CODEBASE_VERSION = "v3.0"
CHUNKS_SIZE = 1000
DATA_FILES_SIZE_MB = 100
VIDEO_FILES_SIZE_MB = 200
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"
QUANTILES = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}
INDEX_FEATURES = ("timestamp", "frame_index", "episode_index", "index", "task_index")
# H.264 (x264), which lerobot's encoder offers beside its default SVT-AV1 and every decoder
# reads, in yuv420p, a key frame every 2 frames (a frame is then found with little decoding),
# constant quality. Not SVT-AV1: run as root, it starts its threads at SCHED_FIFO 99, above the
# control thread (50); measured here, its encode stalled a normal process 357 ms, and the twin's
# camera beside it went stale. x264's threads keep the caller's scheduling.
VIDEO_CODEC, VIDEO_PIX_FMT = "libx264", "yuv420p"
VIDEO_OPTIONS = {"g": "2", "crf": "23", "preset": "veryfast"}
# Images' stats from at most this many frames an episode (lerobot samples them too).
IMAGE_STAT_FRAMES = 100
IMAGE_STAT_SIDE_PX = 150


def dataset_available() -> str | None:
    """None when a dataset can be written; else why not, with the fix."""
    try:
        import av  # noqa: F401
        import pyarrow  # noqa: F401
    except ImportError:
        return "a LeRobot dataset needs pyarrow and av (pip install -e '.[dataset]')"
    return None


@dataclass
class Episode:
    """One episode: state (K, S) and action (K, A) float32, a frame a control cycle; images:
    K RGB frames (H, W, 3) uint8 (any iterable: each is encoded and let go); task: its text."""
    state: np.ndarray
    action: np.ndarray
    images: object
    task: str


@dataclass
class DatasetWriter:
    """Writes a dataset into root, which must not exist or be empty. Add the episodes in
    order, then finish(). fps: an integer (the control rate); state_names, action_names: a
    name an entry; image_key: the video's feature name; image_hw: (H, W) px."""
    root: Path
    fps: int
    state_names: list[str]
    action_names: list[str]
    image_hw: tuple[int, int]
    image_key: str = "observation.images.color"
    robot_type: str = "shapeservo"
    _episodes: list[dict] = field(default_factory=list)
    _columns: dict = field(default_factory=dict)
    _tasks: dict = field(default_factory=dict)
    _frames: int = 0
    _video: object = None
    _stream: object = None

    def __post_init__(self):
        import av

        self.root = Path(self.root)
        if self.root.exists() and any(self.root.iterdir()):
            raise FileExistsError(f"{self.root}: not empty (a dataset is written into a new "
                                  "folder)")
        path = self.root / VIDEO_PATH.format(video_key=self.image_key, chunk_index=0,
                                             file_index=0)
        path.parent.mkdir(parents=True, exist_ok=True)
        self._video = av.open(str(path), "w")
        self._stream = self._video.add_stream(VIDEO_CODEC, rate=self.fps,
                                              options=dict(VIDEO_OPTIONS))
        self._stream.pix_fmt = VIDEO_PIX_FMT
        self._stream.height, self._stream.width = self.image_hw
        for name in ("observation.state", "action", *INDEX_FEATURES):
            self._columns[name] = []

    def add(self, episode: Episode) -> int:
        """Append an episode; returns its frame count."""
        import av

        state = np.asarray(episode.state, np.float32)
        action = np.asarray(episode.action, np.float32)
        k = len(state)
        if k == 0 or action.shape != (k, len(self.action_names)) or \
                state.shape != (k, len(self.state_names)):
            raise ValueError(f"episode {len(self._episodes)}: state {state.shape} and action "
                             f"{action.shape} for {k} frames of {len(self.state_names)} and "
                             f"{len(self.action_names)} entries")
        task_index = self._tasks.setdefault(episode.task, len(self._tasks))
        index = len(self._episodes)
        sampled = set(np.linspace(0, k - 1, min(k, IMAGE_STAT_FRAMES)).round().astype(int))
        image_stats, count = [], 0
        for i, rgb in enumerate(episode.images):
            if i >= k:
                break
            rgb = np.ascontiguousarray(rgb, np.uint8)
            if rgb.shape != (*self.image_hw, 3):
                raise ValueError(f"episode {index}, frame {i}: image {rgb.shape}, the video's "
                                 f"is {(*self.image_hw, 3)}")
            frame = av.VideoFrame.from_ndarray(rgb, format="rgb24")
            frame.pts = self._frames + i        # in 1/fps: the dataset's frame index
            for packet in self._stream.encode(frame):
                self._video.mux(packet)
            if i in sampled:        # every stride-th pixel, as lerobot's ~150 px thumbnails
                stride = max(1, max(self.image_hw) // IMAGE_STAT_SIDE_PX)
                image_stats.append(rgb[::stride, ::stride].reshape(-1, 3) / 255.0)
            count += 1
        if count != k:
            raise ValueError(f"episode {index}: {count} images for {k} frames")
        frame_index = np.arange(k)
        columns = {"observation.state": state, "action": action,
                   "timestamp": (frame_index / self.fps).astype(np.float32),
                   "frame_index": frame_index, "episode_index": np.full(k, index),
                   "index": self._frames + frame_index, "task_index": np.full(k, task_index)}
        for name, values in columns.items():
            self._columns[name].append(values)
        stats = {name: vector_stats(values) for name, values in columns.items()}
        stats[self.image_key] = image_channel_stats(np.concatenate(image_stats), k)
        self._episodes.append({
            "episode_index": index, "tasks": [episode.task], "length": k,
            "from_index": self._frames, "stats": stats})
        self._frames += k
        return k

    def finish(self) -> Path:
        """Write the tables and the metadata, close the video. Returns root."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        if not self._episodes:
            raise ValueError("no episodes to write")
        for packet in self._stream.encode(None):
            self._video.mux(packet)
        self._video.close()
        data = {}
        for name, parts in self._columns.items():
            values = np.concatenate(parts)
            if values.ndim == 2:
                data[name] = pa.FixedSizeListArray.from_arrays(
                    pa.array(values.ravel(), pa.float32()), values.shape[1])
            else:
                data[name] = pa.array(values, pa.float32() if name == "timestamp"
                                      else pa.int64())
        path = self.root / DATA_PATH.format(chunk_index=0, file_index=0)
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.table(data), path)
        self._write_episodes(pa, pq)
        import pandas as pd

        tasks = pd.DataFrame({"task_index": list(self._tasks.values())},
                             index=pd.Index(list(self._tasks), name="task"))
        tasks.to_parquet(self.root / "meta/tasks.parquet")
        overall = {name: merge_stats([e["stats"][name] for e in self._episodes])
                   for name in self._episodes[0]["stats"]}
        _write_json(self.root / "meta/stats.json", _listed(overall))
        _write_json(self.root / "meta/info.json", self._info())
        return self.root

    # ------------------------------------------------------------------ the metadata

    def _write_episodes(self, pa, pq) -> None:
        rows: dict[str, list] = {}
        video = f"videos/{self.image_key}"
        for e in self._episodes:
            row = {"episode_index": e["episode_index"], "tasks": e["tasks"],
                   "length": e["length"], "data/chunk_index": 0, "data/file_index": 0,
                   "dataset_from_index": e["from_index"],
                   "dataset_to_index": e["from_index"] + e["length"],
                   f"{video}/chunk_index": 0, f"{video}/file_index": 0,
                   f"{video}/from_timestamp": e["from_index"] / self.fps,
                   f"{video}/to_timestamp": (e["from_index"] + e["length"]) / self.fps,
                   "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0}
            for name, stats in e["stats"].items():
                for stat, value in stats.items():
                    row[f"stats/{name}/{stat}"] = np.asarray(value).ravel().tolist()
            for key, value in row.items():
                rows.setdefault(key, []).append(value)
        path = self.root / EPISODES_PATH
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.table(rows), path)

    def _info(self) -> dict:
        h, w = self.image_hw
        vector = {"dtype": "float32"}
        index = {"dtype": "int64", "shape": [1], "names": None}
        features = {
            self.image_key: {
                "dtype": "video", "shape": [h, w, 3], "names": ["height", "width", "channels"],
                "info": {"video.height": h, "video.width": w, "video.codec": "h264",
                         "video.pix_fmt": VIDEO_PIX_FMT, "video.is_depth_map": False,
                         "video.fps": self.fps, "video.channels": 3, "has_audio": False}},
            "observation.state": {**vector, "shape": [len(self.state_names)],
                                  "names": list(self.state_names)},
            "action": {**vector, "shape": [len(self.action_names)],
                       "names": list(self.action_names)},
            "timestamp": {"dtype": "float32", "shape": [1], "names": None},
            **{name: dict(index) for name in INDEX_FEATURES[1:]},
        }
        return {"codebase_version": CODEBASE_VERSION, "robot_type": self.robot_type,
                "total_episodes": len(self._episodes), "total_frames": self._frames,
                "total_tasks": len(self._tasks), "chunks_size": CHUNKS_SIZE,
                "data_files_size_in_mb": DATA_FILES_SIZE_MB,
                "video_files_size_in_mb": VIDEO_FILES_SIZE_MB, "fps": self.fps,
                "splits": {"train": f"0:{len(self._episodes)}"}, "data_path": DATA_PATH,
                "video_path": VIDEO_PATH, "features": features}


def vector_stats(values: np.ndarray) -> dict:
    """min, max, mean, std, count and the quantiles of (K,) or (K, D) values, per entry:
    (D,) arrays, or (1,) for a scalar feature (as lerobot's compute_episode_stats)."""
    v = np.asarray(values, np.float64).reshape(len(values), -1)
    out = {"min": v.min(0), "max": v.max(0), "mean": v.mean(0), "std": v.std(0),
           "count": np.array([len(v)])}
    out.update({name: np.quantile(v, q, axis=0) for name, q in QUANTILES.items()})
    return out


def image_channel_stats(pixels: np.ndarray, frames: int) -> dict:
    """An image feature's stats per channel, (3, 1, 1) in [0, 1], from pixels (P, 3); count:
    the episode's frames."""
    out = vector_stats(pixels)
    out = {k: v.reshape(3, 1, 1) for k, v in out.items() if k != "count"}
    out["count"] = np.array([frames])
    return out


def merge_stats(parts: list[dict]) -> dict:
    """The episodes' stats of one feature as one (lerobot's aggregate_feature_stats: pooled
    mean and variance; quantiles weighted by count)."""
    counts = np.array([p["count"][0] for p in parts], float)
    shape = (-1,) + (1,) * (np.ndim(parts[0]["mean"]))
    w = counts.reshape(shape)
    means = np.stack([p["mean"] for p in parts])
    mean = (means * w).sum(0) / counts.sum()
    var = ((np.stack([p["std"] for p in parts]) ** 2 + (means - mean) ** 2) * w).sum(0)
    out = {"min": np.min([p["min"] for p in parts], 0), "max": np.max([p["max"] for p in parts], 0),
           "mean": mean, "std": np.sqrt(var / counts.sum()), "count": np.array([counts.sum()])}
    out["count"] = out["count"].astype(np.int64)
    for name in QUANTILES:
        out[name] = (np.stack([p[name] for p in parts]) * w).sum(0) / counts.sum()
    return out


def _listed(stats: dict) -> dict:
    return {f: {k: np.asarray(v).tolist() for k, v in s.items()} for f, s in stats.items()}


def _write_json(path: Path, value: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(value, indent=2) + "\n")
