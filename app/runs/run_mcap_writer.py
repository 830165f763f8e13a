"""run.mcap's writer: a program of its own, which app.runs.run_mcap starts beside the run.

Why a process and not a thread: foxglove-sdk compresses each chunk (zstd) and computes its CRCs
inside `Channel.log`, holding Python's GIL: a depth frame (1.8 MB) held it for ~25 ms, and the
JPEG chunks for several more. A writer thread took that time from the control thread and the
simulated world (an experiment ran at twice the wall time a cycle it takes without run.mcap).
In a process of its own the writer has its own GIL and the other core; the run hands it each
cycle's images through shared memory (a copy) and the rest as a small message.

Self-contained on purpose: it imports foxglove-sdk, numpy and OpenCV, nothing of the project's
(app.config alone pulls in scipy: a second of start-up), and is started by its path.

Wire: each message is a 4-byte little-endian length and a pickle, on two pipes.
  run -> writer: ("open", settings), then ("cycle", slot, meta), ("scene", reference_m, goal_m,
                 obstacles), ("event", time_s, text, error), and ("close",) (or end of file: the
                 run has died; the file is finished all the same)
  writer -> run: ("ready", live port or None) or ("failed", "file" or "port", why); ("free",
                 slot) once a cycle's slot may be written again; ("error", text); then the end
                 of the file, once the run.mcap is finished
The frames: FrameSlots over one shared file (a memfd), `slots` x (colour (H, W, 3) uint8 and
depth (H, W) uint16).
"""

from __future__ import annotations

import collections
import mmap
import os
import pickle
import select
import signal
import struct
import sys

import cv2
import numpy as np

JPEG_QUALITY = 80
CHUNK_BYTES = 1 << 20
TRUTH_COLOR = (160, 160, 160)        # BGR: the simulated robot's true backbone
GOAL_COLOR = (230, 40, 230)          # BGR, as the app's goal marker
GOAL_DIAMETER_M = 0.016
OBSTACLE_COLOR = (90, 90, 200)       # BGR
OBSTACLE_ALPHA = 0.5
_HEADER = struct.Struct("<I")


# ---------------------------------------------------------------------- the wire

def send_message(fd: int, message) -> None:
    """One message on a pipe (blocking until all of it is written)."""
    data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    view = memoryview(_HEADER.pack(len(data)) + data)
    while view:
        view = view[os.write(fd, view):]


class MessageReader:
    """Reads messages from a pipe: read() blocks for the next one; poll(timeout_s) returns those
    complete within the timeout. None from read() (and `ended`) at the end of the file."""

    def __init__(self, fd: int):
        self.fd = fd
        self._buffer = bytearray()
        self._complete: collections.deque = collections.deque()
        self.ended = False

    def _fill(self) -> None:
        data = os.read(self.fd, 1 << 16)
        if not data:
            self.ended = True
        self._buffer += data
        while len(self._buffer) >= _HEADER.size:
            (n,) = _HEADER.unpack_from(self._buffer)
            if len(self._buffer) < _HEADER.size + n:
                break
            self._complete.append(pickle.loads(self._buffer[_HEADER.size:_HEADER.size + n]))
            del self._buffer[:_HEADER.size + n]

    def read(self):
        while not self._complete and not self.ended:
            self._fill()
        return self._complete.popleft() if self._complete else None

    def poll(self, timeout_s: float) -> list:
        if not self._complete and not self.ended and \
                select.select([self.fd], [], [], max(timeout_s, 0.0))[0]:
            self._fill()
        # What else has arrived already, without waiting again.
        while not self.ended and select.select([self.fd], [], [], 0.0)[0]:
            self._fill()
        out = list(self._complete)
        self._complete.clear()
        return out


class FrameSlots:
    """`slots` colour and depth frames in one shared file: `color[k]` (H, W, 3) uint8 and
    `depth[k]` (H, W) uint16. fd: the file (created here when None)."""

    def __init__(self, slots: int, height: int, width: int, fd: int | None = None):
        self.slots, self.height, self.width = slots, height, width
        color_bytes = slots * height * width * 3
        size = color_bytes + slots * height * width * 2
        if fd is None:
            fd = _anonymous_file("run-mcap-frames")
            os.ftruncate(fd, size)       # sparse: a page is memory only once it is written
        self.fd = fd
        self._map = mmap.mmap(fd, size)
        self.color = np.ndarray((slots, height, width, 3), np.uint8, self._map, 0)
        self.depth = np.ndarray((slots, height, width), np.uint16, self._map, color_bytes)

    def close(self) -> None:
        del self.color, self.depth
        self._map.close()
        os.close(self.fd)


def _anonymous_file(name: str) -> int:
    """A file in memory with no name on any disk: freed when the last process closes it."""
    if hasattr(os, "memfd_create"):
        return os.memfd_create(name)
    import tempfile

    handle = tempfile.TemporaryFile()
    fd = os.dup(handle.fileno())
    handle.close()
    return fd


# ---------------------------------------------------------------------- the writer's side

class OpenFailed(Exception):
    """The file or the live port could not be opened: what ("file" or "port") and why."""

    def __init__(self, what: str, why: str):
        super().__init__(why)
        self.what, self.why = what, why


class TopicWriter:
    """Writes the topics of app.runs.run_mcap into one file (and, with a live port, to
    foxglove-sdk's server). settings: the "open" message's dict."""

    def __init__(self, settings: dict, frames: FrameSlots):
        import foxglove
        from foxglove.channels import (
            CameraCalibrationChannel,
            CompressedImageChannel,
            FrameTransformsChannel,
            ImageAnnotationsChannel,
            LogChannel,
            RawImageChannel,
            SceneUpdateChannel,
        )
        from foxglove.mcap import MCAPWriteOptions

        self._m = foxglove.messages
        self._s = settings
        self._frames = frames
        self._epoch_ns = settings["epoch_ns"]
        self._context = foxglove.Context()
        self.server = None
        if settings["live_port"] is not None:
            try:
                self.server = foxglove.start_server(name="shapeservo", host="127.0.0.1",
                                                    port=settings["live_port"],
                                                    context=self._context)
            except Exception as exc:      # FoxgloveError: the port is taken, or not ours
                raise OpenFailed("port", str(exc)) from exc
        path = settings["path"]
        try:
            self._writer = None if path is None else foxglove.open_mcap(
                path, allow_overwrite=True, context=self._context,
                # This process has one job: the chunks are compressed on its own thread.
                writer_options=MCAPWriteOptions(chunk_size=CHUNK_BYTES, compression_threads=0))
        except Exception as exc:
            if self.server is not None:
                self.server.stop()
            raise OpenFailed("file", str(exc)) from exc
        c = self._context
        self._color = CompressedImageChannel("/camera/color", context=c)
        self._depth = RawImageChannel("/camera/depth", context=c)
        self._calibration = CameraCalibrationChannel("/camera/calibration", context=c)
        self._markers = ImageAnnotationsChannel("/markers", context=c)
        self._shape = SceneUpdateChannel("/robot/shape", context=c)
        self._tf = FrameTransformsChannel("/tf", context=c)
        self._servo = foxglove.Channel("/servo", message_encoding="json", context=c)
        self._events = LogChannel("/events", context=c)
        # (reference backbone (M, 3) m or None, goal (3,) m or None, [(name, triangles)]), all
        # in the base frame
        self._scene_set: tuple = (None, None, [])
        self._last_mode: str | None = None
        self._last_message: str | None = None
        self._next_static_s = -np.inf
        self._next_flush_s = 1.0

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
        if self.server is not None:
            self.server.stop()

    def _stamp(self, time_s: float):
        ns = self._epoch_ns + int(round(time_s * 1e9))
        return ns, self._m.Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)

    def event(self, time_s: float, text: str, error: bool) -> None:
        ns, stamp = self._stamp(time_s)
        level = self._m.LogLevel.Error if error else self._m.LogLevel.Info
        self._events.log(self._m.Log(timestamp=stamp, level=level, message=text,
                                     name="shapeservo"), log_time=ns)

    def scene(self, reference_m, goal_m, obstacles) -> None:
        self._scene_set = (reference_m, goal_m, obstacles)
        self._next_static_s = -np.inf         # the obstacles go out with the next cycle

    def cycle(self, slot: int | None, meta: dict) -> None:
        """One cycle: meta from app.runs.run_mcap.RunMcap._cycle_message; its images in the
        frame slot `slot` (or inline in meta, when they did not fit one)."""
        time_s = meta["time_s"]
        ns, stamp = self._stamp(time_s)
        if time_s >= self._next_static_s:
            self._next_static_s = time_s + 1.0
            self._write_static(ns, stamp)
        color = meta.get("color_bgr")
        if color is None and meta["color_in_slot"]:
            color = self._frames.color[slot]
        if color is not None:
            ok, jpeg = cv2.imencode(".jpg", color,
                                    [int(cv2.IMWRITE_JPEG_QUALITY), self._s["jpeg_quality"]])
            if ok:
                self._color.log(self._m.CompressedImage(
                    timestamp=stamp, frame_id="camera", data=jpeg.tobytes(), format="jpeg"),
                    log_time=ns)
                self._markers.log(self._annotations(meta, stamp), log_time=ns)
        depth = meta.get("depth_raw")
        if depth is None and meta["depth_in_slot"]:
            depth = self._frames.depth[slot]
        if depth is not None:
            h, w = depth.shape
            self._depth.log(self._m.RawImage(
                timestamp=stamp, frame_id="camera", width=w, height=h, encoding="16UC1",
                step=2 * w, data=np.ascontiguousarray(depth, "<u2").tobytes()), log_time=ns)
        self._servo.log(meta["servo"], log_time=ns)
        self._shape.log(self._scene(meta, stamp), log_time=ns)
        mode, message = meta["mode"], meta["message"]
        if mode != self._last_mode or message != self._last_message:
            if mode != self._last_mode or message:
                self.event(time_s, mode + (f": {message}" if message else ""), mode == "fault")
            self._last_mode, self._last_message = mode, message
        if time_s >= self._next_flush_s and self._writer is not None:
            self._next_flush_s = time_s + 1.0
            self._writer.flush()

    def _annotations(self, meta: dict, stamp):
        """The app's overlay (app.ui.overlay) as annotations: Foxglove draws them on the image."""
        m, colors = self._m, self._s["colors"]
        points, circles, texts = [], [], []
        section_colors = colors["sections"]
        if meta["marker_corners"] is not None:
            for k, quad in enumerate(meta["marker_corners"]):
                if not np.all(np.isfinite(quad)):
                    continue
                points.append(m.PointsAnnotation(
                    timestamp=stamp, type=m.PointsAnnotationType.LineLoop,
                    points=[m.Point2(x=float(u), y=float(v)) for u, v in quad], thickness=2.0,
                    outline_color=_rgba(m, section_colors[k % len(section_colors)])))
                texts.append(m.TextAnnotation(
                    timestamp=stamp, text=f"id {k}", font_size=14.0,
                    position=m.Point2(x=float(quad[:, 0].max() + 6), y=float(quad[:, 1].min())),
                    text_color=m.Color(r=1.0, g=1.0, b=1.0, a=1.0),
                    background_color=m.Color(r=0.0, g=0.0, b=0.0, a=0.6)))
        if meta["reference"] is not None:
            for u, v, _ in meta["reference"]:
                circles.append(m.CircleAnnotation(
                    timestamp=stamp, position=m.Point2(x=float(u), y=float(v)), diameter=22.0,
                    thickness=2.0, outline_color=_rgba(m, colors["reference"])))
        points.append(m.PointsAnnotation(
            timestamp=stamp, type=m.PointsAnnotationType.LineStrip, thickness=2.0,
            points=[m.Point2(x=float(u), y=float(v)) for u, v in meta["estimate_px"]],
            outline_color=_rgba(m, colors["estimate"])))
        return m.ImageAnnotations(circles=circles, points=points, texts=texts)

    def _scene(self, meta: dict, stamp):
        m, colors = self._m, self._s["colors"]
        reference_m, goal, _ = self._scene_set
        shapes = [("estimate", meta["estimate_m"], colors["estimate"])]
        if reference_m is not None:
            shapes.append(("reference", reference_m, colors["reference"]))
        if meta["truth_m"] is not None:
            shapes.append(("truth", meta["truth_m"], TRUTH_COLOR))
        entities = [m.SceneEntity(
            timestamp=stamp, frame_id="base", id=name, lines=[m.LinePrimitive(
                type=m.LinePrimitiveLineType.LineStrip, thickness=0.004, color=_rgba(m, color),
                points=[_point(m, p) for p in points])])
            for name, points, color in shapes]
        if goal is not None:
            entities.append(m.SceneEntity(
                timestamp=stamp, frame_id="base", id="goal", spheres=[m.SpherePrimitive(
                    pose=m.Pose(position=m.Vector3(x=float(goal[0]), y=float(goal[1]),
                                                   z=float(goal[2])),
                                orientation=m.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
                    size=m.Vector3(x=GOAL_DIAMETER_M, y=GOAL_DIAMETER_M, z=GOAL_DIAMETER_M),
                    color=_rgba(m, GOAL_COLOR))]))
        return m.SceneUpdate(entities=entities)

    def _obstacles(self, stamp):
        """The obstacles as triangle lists: once a second, not a cycle (a sphere is 320
        triangles, some 30 kB)."""
        m = self._m
        return m.SceneUpdate(entities=[m.SceneEntity(
            timestamp=stamp, frame_id="base", id=f"obstacle/{name}", triangles=[
                m.TriangleListPrimitive(points=[_point(m, p) for p in tris.reshape(-1, 3)],
                                        color=_rgba(m, OBSTACLE_COLOR, OBSTACLE_ALPHA))])
            for name, tris in self._scene_set[2]])

    def _write_static(self, ns: int, stamp) -> None:
        m, s = self._m, self._s
        fx, fy, cx, cy = s["fx"], s["fy"], s["cx"], s["cy"]
        self._calibration.log(m.CameraCalibration(
            timestamp=stamp, frame_id="camera", width=s["width"], height=s["height"],
            distortion_model="plumb_bob", D=[0.0] * 5,
            K=[fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
            R=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            P=[fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0]), log_time=ns)
        w, x, y, z = s["camera_to_base_wxyz"]
        t = s["camera_to_base_m"]
        self._tf.log(m.FrameTransforms(transforms=[m.FrameTransform(
            timestamp=stamp, parent_frame_id="camera", child_frame_id="base",
            translation=m.Vector3(x=float(t[0]), y=float(t[1]), z=float(t[2])),
            rotation=m.Quaternion(x=float(x), y=float(y), z=float(z), w=float(w)))]),
            log_time=ns)
        if self._scene_set[2]:
            self._shape.log(self._obstacles(stamp), log_time=ns)


def _point(m, p):
    return m.Point3(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def _rgba(m, bgr, alpha: float = 1.0):
    b, g, r = bgr
    return m.Color(r=r / 255, g=g / 255, b=b / 255, a=alpha)


def serve(inbox_fd: int, outbox_fd: int, frames_fd: int) -> int:
    """The writer's loop, until ("close",) or the end of the inbox."""
    inbox = MessageReader(inbox_fd)
    opening = inbox.read()
    if opening is None:
        return 0
    settings = opening[1]
    frames = FrameSlots(settings["slots"], settings["height"], settings["width"], frames_fd)
    try:
        writer = TopicWriter(settings, frames)
    except OpenFailed as exc:         # said to the run, which refuses to start
        send_message(outbox_fd, ("failed", exc.what, exc.why))
        return 0
    except Exception as exc:  # noqa: BLE001
        send_message(outbox_fd, ("failed", "file", f"{type(exc).__name__}: {exc}"))
        return 0
    send_message(outbox_fd, ("ready", None if writer.server is None else writer.server.port))
    while True:
        message = inbox.read()
        if message is None or message[0] == "close":
            break
        try:
            if message[0] == "cycle":
                writer.cycle(message[1], message[2])
            elif message[0] == "scene":
                writer.scene(*message[1:])
            elif message[0] == "event":
                writer.event(*message[1:])
        except Exception as exc:  # noqa: BLE001 - a recording must never stop the run
            _tell(outbox_fd, ("error", f"run.mcap: {type(exc).__name__}: {exc}"))
        finally:
            if message[0] == "cycle" and message[1] is not None:
                _tell(outbox_fd, ("free", message[1]))
    try:
        writer.close()
    except Exception as exc:  # noqa: BLE001
        _tell(outbox_fd, ("error", f"run.mcap: closing: {type(exc).__name__}: {exc}"))
    return 0


def _tell(fd: int, message) -> None:
    try:
        send_message(fd, message)
    except OSError:
        pass                 # the run has gone: the file is still finished


if __name__ == "__main__":
    # Ctrl-C reaches the run, which closes this writer; a terminal's signal must not end it
    # before it has finished the file (it runs in a session of its own, too).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    cv2.setNumThreads(1)     # its pool (a thread a core) took the control thread's core in bursts
    sys.exit(serve(*(int(a) for a in sys.argv[1:4])))
