"""A run.mcap read back for review (app/runs/run_mcap.py wrote it): the cycles' /servo messages
and the /events at once; a cycle's camera image, overlay (/markers) and shapes (/robot/shape)
when asked for.

An indexed file (every run that ended, even by Ctrl-C or SIGTERM) is read by seeking: opening
it keeps only /servo, /events, /tf and /camera/calibration (every chunk is still decompressed
once, as they hold every topic), and a cycle costs the one chunk (<= 1 MB) that holds it.
Measured on a minute at 10 Hz with depth (103 MB; tests/benchmarks/bench_mcap.py): opened in
0.65 s holding 4.7 MB, a cycle read in 3.4 ms. A file without its index (a run killed
outright) is read once from its start to its last complete chunk, and its cycles are kept in
memory.

Reading needs the `mcap` and `mcap-protobuf-support` packages (the `recording` extra).
"""

from __future__ import annotations

import json
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from app.config import ConfigError
from core.camera_model import Intrinsics
from core.rotations import make_transform, wxyz_to_matrix

CYCLE_TOPICS = ("/camera/color", "/markers", "/robot/shape")
INDEX_TOPICS = ("/servo", "/events", "/tf", "/camera/calibration")
FOXGLOVE_ERROR_LEVELS = (4, 5)      # foxglove.Log: ERROR, FATAL


@dataclass(frozen=True)
class Event:
    time_s: float          # since the run's first cycle
    text: str
    error: bool


@dataclass
class Overlay:
    """/markers of a cycle in plain arrays: what app.ui.review_app draws on the image.
    lines: [(points (P, 2) px, closed, rgb 0-255, thickness px)]; circles: [(centre (2,) px,
    diameter px, rgb)]; texts: [(position (2,) px, text)]."""
    lines: list = field(default_factory=list)
    circles: list = field(default_factory=list)
    texts: list = field(default_factory=list)


@dataclass
class Cycle:
    """What one cycle recorded beside its /servo message. jpeg: the camera frame's bytes (None:
    the cycle had no frame); shapes: {name: (points (M, 3) in the base frame, rgb 0-255)};
    goal_base_m: (3,) the goal in the base frame, or None."""
    jpeg: bytes | None
    overlay: Overlay
    shapes: dict
    goal_base_m: np.ndarray | None = None


def run_mcap_of(folder: Path) -> Path:
    """A run's folder (or its run.mcap itself) -> its run.mcap. ConfigError when none."""
    folder = Path(folder)
    path = folder if folder.suffix == ".mcap" else folder / "run.mcap"
    if not path.is_file():
        raise ConfigError(f"{folder}: no run.mcap (every experiment, task trial and app "
                          "recording writes one)")
    return path


def reading_available() -> str | None:
    """None when run.mcap can be read; else why not, with the fix."""
    try:
        import mcap  # noqa: F401
        import mcap_protobuf  # noqa: F401
    except ImportError:
        return ("reading run.mcap needs mcap and mcap-protobuf-support "
                "(pip install -e '.[recording]')")
    return None


class RecordedRun:
    """servo: one dict a cycle (run_mcap.servo_message); times_s: (K,) their times since the
    first cycle; log_times_ns: (K,) their MCAP log times; events: [Event]; intrinsics and
    cam_T_base (4x4): the camera the loop used, as /camera/calibration and /tf have them;
    obstacles: {name: (triangles (F, 3, 3) m in the base frame, rgb 0-255)}, as /robot/shape
    wrote them first (they stay put through a run)."""

    def __init__(self, path: Path):
        from mcap.exceptions import McapError
        from mcap.reader import SeekingReader
        from mcap_protobuf.decoder import DecoderFactory

        self.path = Path(path)
        if not self.path.is_file():
            raise ConfigError(f"{self.path}: no such file")
        self._decoders = [DecoderFactory(), _JsonDecoders()]
        self._file = open(self.path, "rb")    # noqa: SIM115 - held open for seeking; close()
        self._lock = threading.Lock()          # one reader, many viser callback threads
        self._kept: dict[int, dict] | None = None
        try:
            try:
                self._reader = SeekingReader(self._file, decoder_factories=self._decoders)
            except McapError as exc:
                raise ConfigError(f"{self.path}: not an MCAP file ({exc})") from exc
            try:
                indexed = self._reader.get_summary() is not None
            except (McapError, StopIteration, ValueError, OSError):
                indexed = False     # no footer: a run killed outright
            self.indexed = indexed
            self.obstacles: dict = {}
            self._read(INDEX_TOPICS if indexed else None)
            if indexed and len(self.log_times_ns):
                self._read_obstacles()
        except BaseException:
            self._file.close()
            raise
        if not self.servo:
            self._file.close()
            raise ConfigError(f"{self.path}: no /servo messages: not a shapeservo run.mcap, "
                              "or a run that ended before its first cycle")

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> RecordedRun:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1])

    def index_at(self, time_s: float) -> int:
        """The cycle at time_s (the last one at or before it)."""
        k = int(np.searchsorted(self.times_s, time_s + 1e-9, side="right")) - 1
        return min(max(k, 0), len(self.times_s) - 1)

    def errors_px(self) -> np.ndarray:
        """(K, 2) the whole shape's and the end effector's image error (px; NaN where not
        known), from /servo's err_px per section: the norm over sections, and the last one."""
        out = np.full((len(self.servo), 2), np.nan)
        for k, msg in enumerate(self.servo):
            err = msg.get("err_px")
            if err and all(e is not None for e in err):
                e = np.asarray(err, float)
                out[k] = np.linalg.norm(e), e[-1]
        return out

    def cycle(self, k: int) -> Cycle:
        ns = int(self.log_times_ns[k])
        if self._kept is not None:
            return self._cycle(self._kept.get(ns, {}))
        found: dict = {}
        with self._lock:
            for _s, channel, _m, decoded in self._reader.iter_decoded_messages(
                    topics=list(CYCLE_TOPICS), starting_at=ns, ending_at=ns):
                _keep(found, channel.topic, decoded)
        return self._cycle(found)

    def color_frames(self):
        """Every /camera/color frame in log time order: (log time ns, JPEG bytes)."""
        if self._kept is not None:
            for ns in sorted(self._kept):
                image = self._kept[ns].get("/camera/color")
                if image is not None:
                    yield ns, bytes(image.data)
            return
        with self._lock:
            messages = list(self._reader.iter_decoded_messages(
                topics=["/camera/color"], log_time_order=True))
        for _s, _channel, message, decoded in messages:
            yield message.log_time, bytes(decoded.data)

    # ------------------------------------------------------------------ reading

    def _read(self, topics) -> None:
        """topics None: every message, from the start (the file has no index), the cycles'
        own kept by log time."""
        from mcap.exceptions import McapError
        from mcap.reader import NonSeekingReader

        servo, times, events = [], [], []
        self.intrinsics: Intrinsics | None = None
        self.cam_T_base = np.eye(4)
        if topics is None:
            self._kept = {}
            self._file.seek(0)
            source = NonSeekingReader(self._file, decoder_factories=self._decoders)
        else:
            source = self._reader
        messages = source.iter_decoded_messages(topics=None if topics is None else list(topics),
                                                log_time_order=False)
        try:
            for _schema, channel, message, decoded in messages:
                topic = channel.topic
                if topic == "/servo":
                    servo.append(decoded)
                    times.append(message.log_time)
                elif topic == "/events":
                    events.append((message.log_time, decoded.message,
                                   int(decoded.level) in FOXGLOVE_ERROR_LEVELS))
                elif topic == "/tf" and decoded.transforms:
                    self.cam_T_base = _transform(decoded.transforms[0])
                elif topic == "/camera/calibration" and self.intrinsics is None:
                    k = decoded.K
                    self.intrinsics = Intrinsics(width=int(decoded.width),
                                                 height=int(decoded.height), fx=k[0], fy=k[4],
                                                 cx=k[2], cy=k[5])
                elif self._kept is not None and topic in CYCLE_TOPICS:
                    _keep(self._kept.setdefault(message.log_time, {}), topic, decoded)
                    if topic == "/robot/shape" and not self.obstacles:
                        self.obstacles = _obstacles(decoded)
        except (McapError, EOFError, ValueError) as exc:
            if topics is not None:
                raise ConfigError(f"{self.path}: {type(exc).__name__}: {exc}") from exc
            # The streaming reader stops at the last complete chunk of a file cut short.
        order = np.argsort(np.asarray(times, np.int64), kind="stable")
        self.servo = [servo[i] for i in order]
        self.log_times_ns = np.asarray(times, np.int64)[order]
        start = int(self.log_times_ns[0]) if len(order) else 0
        self.times_s = (self.log_times_ns - start) / 1e9
        self.events = sorted((Event((t - start) / 1e9, text, error)
                              for t, text, error in events), key=lambda e: e.time_s)
        if self.intrinsics is None and len(order):
            raise ConfigError(f"{self.path}: no /camera/calibration")

    def _read_obstacles(self) -> None:
        """The obstacles from the first second's /robot/shape (written once a second)."""
        first = int(self.log_times_ns[0])
        with self._lock:
            for _s, _c, _m, decoded in self._reader.iter_decoded_messages(
                    topics=["/robot/shape"], starting_at=first,
                    ending_at=first + 1_100_000_000):
                self.obstacles = self.obstacles or _obstacles(decoded)

    def _cycle(self, found: dict) -> Cycle:
        image = found.get("/camera/color")
        shapes, goal = _shapes(found.get("/robot/shape", []))
        return Cycle(jpeg=None if image is None else bytes(image.data),
                     overlay=_overlay(found.get("/markers")), shapes=shapes, goal_base_m=goal)


def _keep(found: dict, topic: str, decoded) -> None:
    """A cycle's messages by topic; /robot/shape may hold two at one time (the cycle's, and the
    obstacles' of that second)."""
    if topic == "/robot/shape":
        found.setdefault(topic, []).append(decoded)
    else:
        found[topic] = decoded


class _JsonDecoders:
    """/servo's JSON for the mcap reader (mcap-protobuf-support decodes the rest)."""

    def decoder_for(self, message_encoding: str, schema):
        return json.loads if message_encoding == "json" else None


def _rgb(color) -> tuple:
    return tuple(int(round(255 * c)) for c in (color.r, color.g, color.b))


def _overlay(annotations) -> Overlay:
    out = Overlay()
    if annotations is None:
        return out
    for p in annotations.points:
        pts = np.array([[q.x, q.y] for q in p.points], float).reshape(-1, 2)
        # PointsAnnotation.Type: LINE_LOOP = 2 (closed), LINE_STRIP = 3
        out.lines.append((pts, int(p.type) == 2, _rgb(p.outline_color), float(p.thickness)))
    for c in annotations.circles:
        out.circles.append((np.array([c.position.x, c.position.y]), float(c.diameter),
                            _rgb(c.outline_color)))
    for t in annotations.texts:
        out.texts.append((np.array([t.position.x, t.position.y]), t.text))
    return out


def _shapes(updates) -> tuple[dict, np.ndarray | None]:
    """The lines of a cycle's /robot/shape by entity id, and the goal (the "goal" sphere)."""
    out, goal = {}, None
    for update in updates:
        for entity in update.entities:
            for line in entity.lines:
                pts = np.array([[p.x, p.y, p.z] for p in line.points], float).reshape(-1, 3)
                out[entity.id] = (pts, _rgb(line.color))
            if entity.id == "goal" and entity.spheres:
                p = entity.spheres[0].pose.position
                goal = np.array([p.x, p.y, p.z], float)
    return out, goal


def _obstacles(update) -> dict:
    out = {}
    for entity in update.entities:
        if entity.id.startswith("obstacle/") and entity.triangles:
            tri = entity.triangles[0]
            pts = np.array([[p.x, p.y, p.z] for p in tri.points], float).reshape(-1, 3, 3)
            out[entity.id.removeprefix("obstacle/")] = (pts, _rgb(tri.color))
    return out


def _transform(tf) -> np.ndarray:
    r, t = tf.rotation, tf.translation
    return make_transform(wxyz_to_matrix([r.w, r.x, r.y, r.z]), [t.x, t.y, t.z])
