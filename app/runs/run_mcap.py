"""Every run as MCAP, in Foxglove's schemas (foxglove-sdk), beside log.csv: `run.mcap`.

Topics (names fixed: tools and layouts rely on them):
  /camera/color        foxglove.CompressedImage (JPEG), every frame the loop used
  /camera/depth        foxglove.RawImage (16UC1, the aligned depth in the camera's z16 units), at
                       most [record] depth_hz (2 Hz) of those frames
  /camera/calibration  foxglove.CameraCalibration, the intrinsics the loop used (once a second)
  /markers             foxglove.ImageAnnotations with every frame: the detected markers' outlines
                       and ids, the reference features as circles, the estimated arcs projected
                       as a line (the overlay the app draws)
  /robot/shape         foxglove.SceneUpdate a cycle, in the base frame: the estimated backbone, the
                       reference shape and the goal (where the run has them: set_scene) and, in
                       simulation, the true backbone (which the controller never sees); the
                       obstacles as triangle lists once a second (entities "obstacle/<name>",
                       which Foxglove keeps until they are written again)
  /tf                  foxglove.FrameTransforms, camera -> robot base (once a second)
  /servo               JSON, one message a cycle: time, mode, message, the errors of every
                       section (px and mm, as log.csv has them), the features and references,
                       the estimated, commanded and measured tendon lengths, the stage timings,
                       the markers seen and the reasons of those rejected
  /events              foxglove.Log: mode changes and the messages that came with them (a fault's
                       reason is an Error), and what the runner says (event()): an operator's
                       action and who pressed it, a waypoint switch, a gripper action

Log times are the loop's clock from an epoch: simulated runs from SIMULATED_EPOCH_S (so that two
runs of the same sweep give the same file), runs on the wall clock from the Unix time the run
started. The writer runs on a thread of its own (a JPEG costs milliseconds that a cycle on the
wall clock should not wait for); the file is flushed every second of log time, so a run killed
outright loses at most its last second.
"""

from __future__ import annotations

import queue
import threading
import time
from pathlib import Path

import cv2
import numpy as np

from app.config import ConfigError
from app.control.cycle_log import section_errors
from app.control.cycle_record import CycleRecord, Mode
from app.runs.plot import ESTIMATE_COLOR, REFERENCE_COLOR, SECTION_COLORS, backbone_pixels
from core.pcc import backbone_points
from core.robot_model import RobotModel
from core.rotations import matrix_to_wxyz

SIMULATED_EPOCH_S = 946_684_800      # 2000-01-01T00:00:00Z
JPEG_QUALITY = 80
CHUNK_BYTES = 1 << 20
TOPICS = ("/camera/color", "/camera/depth", "/camera/calibration", "/markers", "/robot/shape",
          "/tf", "/servo", "/events")
TRUTH_COLOR = (160, 160, 160)        # BGR: the simulated robot's true backbone
GOAL_COLOR = (230, 40, 230)          # BGR, as the app's goal marker
GOAL_DIAMETER_M = 0.016
OBSTACLE_COLOR = (90, 90, 200)       # BGR
OBSTACLE_ALPHA = 0.5


def mcap_available() -> str | None:
    """None when run.mcap can be written; else why not, with the fix."""
    try:
        import foxglove  # noqa: F401
    except ImportError:
        return "run.mcap not written: it needs foxglove-sdk (pip install -e '.[recording]')"
    return None


class RunMcap:
    """Writes one run. add(record) from the loop's listener; close() at the end (also on
    Ctrl-C: the file is then finished and indexed)."""

    def __init__(self, path: Path | None, model: RobotModel, epoch_s: float,
                 wait_when_behind: bool = True, live_port: int | None = None,
                 depth_hz: float = 2.0, jpeg_quality: int = JPEG_QUALITY):
        """path: the file (None: none, only the live view); wait_when_behind: on a simulated
        clock the loop waits for the writer (the file then has every cycle); on the wall clock
        a cycle never waits: what the writer cannot take is dropped and counted (`dropped`).
        live_port: the same topics served live to Foxglove on 127.0.0.1 (foxglove.start_server,
        WebSocket subprotocol foxglove.sdk.v1). depth_hz, jpeg_quality: [record] (app.config.
        record)."""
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
        self._model = model
        # (reference bend (N, 3) or None, goal (3,) m in the base frame or None, obstacles
        # [(name, triangles (F, 3, 3) m in the base frame)]): one tuple, replaced whole by
        # set_scene, so that the writer's thread never reads half of a new scene.
        self._scene_set: tuple = (None, None, [])
        self._intr = model.intrinsics
        self._cam_T_base = np.asarray(model.cam_T_base, float)
        self._epoch_ns = int(round(epoch_s * 1e9))
        # A context of its own: runs in one process (a sweep) write files of their own.
        self._context = foxglove.Context()
        self.server = None
        if live_port is not None:
            try:
                self.server = foxglove.start_server(
                    name="shapeservo", host="127.0.0.1", port=live_port, context=self._context)
            except RuntimeError as exc:       # FoxgloveError: the port is taken, or not ours
                raise ConfigError(f"--foxglove-port: {live_port}: {exc}") from exc
        self._writer = None if path is None else foxglove.open_mcap(
            Path(path), allow_overwrite=True, context=self._context,
            # Chunks compressed on the writer's thread, not on zstd's pool of one a core: those
            # would compete with the control thread.
            writer_options=MCAPWriteOptions(chunk_size=CHUNK_BYTES, compression_threads=0))
        self._color = CompressedImageChannel("/camera/color", context=self._context)
        self._depth = RawImageChannel("/camera/depth", context=self._context)
        self._depth_period_s = np.inf if depth_hz <= 0 else 1.0 / depth_hz
        self._last_depth_s = -np.inf
        self._jpeg_quality = int(jpeg_quality)
        self._calibration = CameraCalibrationChannel("/camera/calibration",
                                                     context=self._context)
        self._markers = ImageAnnotationsChannel("/markers", context=self._context)
        self._shape = SceneUpdateChannel("/robot/shape", context=self._context)
        self._tf = FrameTransformsChannel("/tf", context=self._context)
        self._servo = foxglove.Channel("/servo", message_encoding="json", context=self._context)
        self._events = LogChannel("/events", context=self._context)
        # Each item holds a frame (2.7 MB of colour, 1.8 of depth at 1280 x 720): a writer
        # stuck behind may hold at most ~150 MB of them.
        self._queue: queue.Queue = queue.Queue(maxsize=32)
        self._last_mode: Mode | None = None
        self._last_message: str | None = None
        self._next_static_s = -np.inf
        self._next_flush_s = 1.0
        self.error: str | None = None
        self.dropped = 0
        self._wait = wait_when_behind
        self._thread = threading.Thread(target=self._run, name="run-mcap", daemon=True)
        self._thread.start()

    @classmethod
    def for_loop(cls, path: Path | None, model: RobotModel, record, clock,
                 live_port: int | None = None) -> RunMcap:
        """For a loop on clock (app.control.clock): on a simulated one the times start at
        SIMULATED_EPOCH_S and the loop waits for the writer; on the wall clock they are Unix
        time and a cycle never waits. record: the [record] table (app.config.record)."""
        real_time = getattr(clock, "real_time", True)
        return cls(path, model, time.time() - clock.now() if real_time else SIMULATED_EPOCH_S,
                   wait_when_behind=not real_time, live_port=live_port,
                   depth_hz=record.depth_hz, jpeg_quality=record.jpeg_quality)

    def set_scene(self, reference_bend: np.ndarray | None = None,
                  goal_base_m: np.ndarray | None = None, obstacles=()) -> None:
        """What /robot/shape shows beside the estimate from now on: the reference shape's bend
        (N, 3), the goal (3,) m and the obstacles (core.obstacles.Obstacle meshes), all in the
        robot's base frame."""
        bend = None if reference_bend is None else np.array(reference_bend, float)
        goal = None if goal_base_m is None else np.array(goal_base_m, float).reshape(3)
        tris = [(o.name, np.asarray(o.mesh.triangles, float)) for o in obstacles]
        self._scene_set = (bend, goal, tris)
        self._next_static_s = -np.inf         # the obstacles go out with the next cycle

    def add(self, record: CycleRecord, true_backbone_m: np.ndarray | None = None) -> None:
        """From the loop's listener: handed to the writer's thread. true_backbone_m: (M, 3) the
        simulated robot's backbone in the base frame (the truth), or None."""
        try:
            self._queue.put((record, true_backbone_m), block=self._wait)
        except queue.Full:
            self.dropped += 1

    def event(self, time_s: float, text: str, error: bool = False) -> None:
        """An event in /events beside the mode changes: an operator's action (who pressed
        what), a waypoint switch, a gripper action. time_s: on the loop's clock."""
        try:
            self._queue.put(("event", time_s, text, error), block=self._wait)
        except queue.Full:
            self.dropped += 1

    def close(self) -> None:
        self._queue.put(None)
        self._thread.join()
        if self._writer is not None:
            self._writer.close()
        if self.server is not None:
            self.server.stop()

    # ------------------------------------------------------------------ the writer's thread

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            try:
                if item[0] == "event":
                    self._event(*item[1:])
                else:
                    self._write(*item)
            except Exception as exc:  # noqa: BLE001 - a recording must never stop the run
                self.error = f"run.mcap: {type(exc).__name__}: {exc}"

    def _stamp(self, time_s: float):
        ns = self._epoch_ns + int(round(time_s * 1e9))
        return ns, self._m.Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)

    def _event(self, time_s: float, text: str, error: bool) -> None:
        ns, stamp = self._stamp(time_s)
        level = self._m.LogLevel.Error if error else self._m.LogLevel.Info
        self._events.log(self._m.Log(timestamp=stamp, level=level, message=text,
                                     name="shapeservo"), log_time=ns)

    def _write(self, rec: CycleRecord, truth_m: np.ndarray | None) -> None:
        ns, stamp = self._stamp(rec.time_s)
        if rec.time_s >= self._next_static_s:
            self._next_static_s = rec.time_s + 1.0
            self._write_static(ns, stamp)
        if rec.color_bgr is not None:
            ok, jpeg = cv2.imencode(".jpg", rec.color_bgr,
                                    [int(cv2.IMWRITE_JPEG_QUALITY), self._jpeg_quality])
            if ok:
                self._color.log(self._m.CompressedImage(
                    timestamp=stamp, frame_id="camera", data=jpeg.tobytes(), format="jpeg"),
                    log_time=ns)
                self._markers.log(self._annotations(rec, stamp), log_time=ns)
        # (depth_hz 0: none; inf - inf would let the first frame through)
        if rec.depth_raw is not None and np.isfinite(self._depth_period_s) and \
                rec.time_s - self._last_depth_s >= self._depth_period_s - 1e-9:
            self._last_depth_s = rec.time_s       # at most depth_hz, whatever the jitter
            h, w = rec.depth_raw.shape
            self._depth.log(self._m.RawImage(
                timestamp=stamp, frame_id="camera", width=w, height=h, encoding="16UC1",
                step=2 * w, data=np.ascontiguousarray(rec.depth_raw, "<u2").tobytes()),
                log_time=ns)
        self._servo.log(servo_message(rec), log_time=ns)
        self._shape.log(self._scene(rec, truth_m, stamp), log_time=ns)
        if rec.mode is not self._last_mode or rec.message != self._last_message:
            if rec.mode is not self._last_mode or rec.message:
                self._event(rec.time_s, rec.mode.value + (f": {rec.message}" if rec.message
                                                          else ""), rec.mode is Mode.FAULT)
            self._last_mode, self._last_message = rec.mode, rec.message
        if rec.time_s >= self._next_flush_s and self._writer is not None:
            self._next_flush_s = rec.time_s + 1.0
            self._writer.flush()

    def _annotations(self, rec: CycleRecord, stamp):
        """The app's overlay (app.ui.overlay) as annotations: Foxglove draws them on the image."""
        m = self._m
        points, circles, texts = [], [], []
        if rec.marker_corners is not None:
            for k, quad in enumerate(np.asarray(rec.marker_corners, float)):
                if not np.all(np.isfinite(quad)):
                    continue
                points.append(m.PointsAnnotation(
                    timestamp=stamp, type=m.PointsAnnotationType.LineLoop,
                    points=[m.Point2(x=float(u), y=float(v)) for u, v in quad], thickness=2.0,
                    outline_color=_rgba(m, SECTION_COLORS[k % len(SECTION_COLORS)])))
                texts.append(m.TextAnnotation(
                    timestamp=stamp, text=f"id {k}", font_size=14.0,
                    position=m.Point2(x=float(quad[:, 0].max() + 6), y=float(quad[:, 1].min())),
                    text_color=m.Color(r=1.0, g=1.0, b=1.0, a=1.0),
                    background_color=m.Color(r=0.0, g=0.0, b=0.0, a=0.6)))
        if rec.reference is not None:
            for u, v, _ in np.asarray(rec.reference, float):
                circles.append(m.CircleAnnotation(
                    timestamp=stamp, position=m.Point2(x=float(u), y=float(v)), diameter=22.0,
                    thickness=2.0, outline_color=_rgba(m, REFERENCE_COLOR)))
        arc = backbone_pixels(self._model, rec.estimated_bend)
        points.append(m.PointsAnnotation(
            timestamp=stamp, type=m.PointsAnnotationType.LineStrip, thickness=2.0,
            points=[m.Point2(x=float(u), y=float(v)) for u, v in arc],
            outline_color=_rgba(m, ESTIMATE_COLOR)))
        return m.ImageAnnotations(circles=circles, points=points, texts=texts)

    def _scene(self, rec: CycleRecord, truth_m, stamp):
        m = self._m
        reference_bend, goal, _ = self._scene_set
        shapes = [("estimate", backbone_points(rec.estimated_bend, 16), ESTIMATE_COLOR)]
        if reference_bend is not None:
            shapes.append(("reference", backbone_points(reference_bend, 16), REFERENCE_COLOR))
        if truth_m is not None:
            shapes.append(("truth", np.asarray(truth_m, float), TRUTH_COLOR))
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
        m, i = self._m, self._intr
        self._calibration.log(m.CameraCalibration(
            timestamp=stamp, frame_id="camera", width=i.width, height=i.height,
            distortion_model="plumb_bob", D=[0.0] * 5,
            K=[i.fx, 0.0, i.cx, 0.0, i.fy, i.cy, 0.0, 0.0, 1.0],
            R=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            P=[i.fx, 0.0, i.cx, 0.0, 0.0, i.fy, i.cy, 0.0, 0.0, 0.0, 1.0, 0.0]), log_time=ns)
        w, x, y, z = matrix_to_wxyz(self._cam_T_base[:3, :3])
        t = self._cam_T_base[:3, 3]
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


def _list(a) -> list | None:
    return None if a is None else np.asarray(a, float).tolist()


def servo_message(rec: CycleRecord) -> dict:
    """The /servo message of a cycle (JSON: NaN written as null)."""
    err_px, err_mm = section_errors(rec)
    msg = {
        "time_s": rec.time_s, "frame_time_s": rec.frame_time_s, "mode": rec.mode.value,
        "message": rec.message, "commanded": rec.commanded,
        "err_px": _list(err_px), "err_mm": _list(err_mm),
        "features": _list(rec.features), "visible": [bool(v) for v in rec.visible],
        "reference": _list(rec.reference),
        "estimated_lengths_m": _list(rec.estimated_lengths_m),
        "setpoint_m": _list(rec.setpoint_m), "measured_m": _list(rec.measured_m),
        "timings_ms": dict(rec.timings_ms), "read_ms": rec.read_ms, "sim_ms": rec.sim_ms,
        "rejected": list(rec.rejected), "stops": rec.stops,
    }
    return _nulls(msg)


def _nulls(value):
    """NaN -> None throughout (JSON has no NaN)."""
    if isinstance(value, float):
        return None if not np.isfinite(value) else value
    if isinstance(value, dict):
        return {k: _nulls(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_nulls(v) for v in value]
    return value
