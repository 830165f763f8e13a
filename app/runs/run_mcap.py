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
started. The writer is a process of its own (app.runs.run_mcap_writer: foxglove-sdk holds the
GIL while it compresses a chunk, which a thread would take from the control thread); a cycle
costs the run a copy of its frames into shared memory and a small message. The file is flushed
every second of log time, so a run killed outright loses at most its last second (and the
writer, which outlives it, finishes the file with what it was given).
"""

from __future__ import annotations

import fcntl
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from app.config import ConfigError
from app.control.cycle_log import section_errors
from app.control.cycle_record import CycleRecord
from app.runs import run_mcap_writer as wire
from app.runs.plot import ESTIMATE_COLOR, REFERENCE_COLOR, SECTION_COLORS, backbone_pixels
from app.runs.run_mcap_writer import (  # noqa: F401 - the style, for the review's scene
    GOAL_COLOR,
    GOAL_DIAMETER_M,
    JPEG_QUALITY,
    OBSTACLE_COLOR,
    TRUTH_COLOR,
)
from core.pcc import arc_from_bend, backbone_points
from core.robot_model import RobotModel
from core.rotations import matrix_to_wxyz

SIMULATED_EPOCH_S = 946_684_800      # 2000-01-01T00:00:00Z
TOPICS = ("/camera/color", "/camera/depth", "/camera/calibration", "/markers", "/robot/shape",
          "/tf", "/servo", "/events")
# Frames handed to the writer and not yet written (each 2.7 MB of colour, 1.8 of depth at
# 1280 x 720, as shared memory that is only resident once written): at most this many.
FRAME_SLOTS = 16
PIPE_BYTES = 1 << 20                 # room for the messages of every slot and the events
CLOSE_TIMEOUT_S = 120.0              # the writer's last chunks and index, on a slow disk


def mcap_available() -> str | None:
    """None when run.mcap can be written; else why not, with the fix."""
    try:
        import foxglove  # noqa: F401
    except ImportError:
        return "run.mcap not written: it needs foxglove-sdk (pip install -e '.[recording]')"
    return None


# An /events text that says what the run's task is (a dataset's task text: `export lerobot`).
TASK_EVENT = "episode task: "

# What foxglove-sdk prints for each message it could not write (its log's error line).
MCAP_WRITE_ERROR = "error logging message: "

class RunMcap:
    """Writes one run. add(record) from the loop's listener; close() at the end (also on
    Ctrl-C: the file is then finished and indexed). Safe to call from any thread."""

    def __init__(self, path: Path | None, model: RobotModel, epoch_s: float,
                 wait_when_behind: bool = True, live_port: int | None = None,
                 depth_hz: float = 2.0, jpeg_quality: int = JPEG_QUALITY, gripper=None):
        """path: the file (None: none, only the live view); wait_when_behind: on a simulated
        clock the loop waits for the writer (the file then has every cycle); on the wall clock
        a cycle never waits: what the writer cannot take is dropped and counted (`dropped`).
        live_port: the same topics served live to Foxglove on 127.0.0.1 (foxglove.start_server,
        WebSocket subprotocol foxglove.sdk.v1; 0: a free port, `live_port` after). depth_hz,
        jpeg_quality: [record] (app.config.record). gripper: the run's
        (drivers.interfaces.Gripper) or None: its `closed` goes in /servo."""
        self._model = model
        self._lock = threading.Lock()        # the listener, the UI's threads and close()
        self._depth_period_s = np.inf if depth_hz <= 0 else 1.0 / depth_hz
        self._last_depth_s = -np.inf
        self._wait = wait_when_behind
        self.error: str | None = None
        self.dropped = 0
        self.gripper = gripper
        self.live_port: int | None = None
        self._closed = self._closing = False
        intr = model.intrinsics
        self._frames = wire.FrameSlots(FRAME_SLOTS, intr.height, intr.width)
        self._free = list(range(FRAME_SLOTS))
        to_writer_r, self._to_writer = os.pipe()
        from_writer, from_writer_w = os.pipe()
        try:
            fcntl.fcntl(self._to_writer, fcntl.F_SETPIPE_SZ, PIPE_BYTES)
        except (AttributeError, OSError):
            pass                  # a smaller pipe: a message may then wait for the writer
        self._process = subprocess.Popen(
            [sys.executable, wire.__file__, str(to_writer_r), str(from_writer_w),
             str(self._frames.fd)],
            pass_fds=(to_writer_r, from_writer_w, self._frames.fd), start_new_session=True,
            stderr=subprocess.PIPE)
        # foxglove-sdk does not raise a failed write (a full disk, a pulled USB stick): it
        # prints a line a message on stderr. The first is the run's error; the rest, one a
        # message for the rest of the run, are counted, not printed.
        self.write_errors_hidden = 0
        self._stderr = threading.Thread(target=self._watch_stderr, name="run-mcap-stderr",
                                        daemon=True)
        self._stderr.start()
        os.close(to_writer_r)
        os.close(from_writer_w)
        self._replies = wire.MessageReader(from_writer)
        cam_T_base = np.asarray(model.cam_T_base, float)
        wire.send_message(self._to_writer, ("open", {
            "path": None if path is None else str(Path(path)), "live_port": live_port,
            "epoch_ns": int(round(epoch_s * 1e9)), "jpeg_quality": int(jpeg_quality),
            "slots": FRAME_SLOTS, "height": intr.height, "width": intr.width,
            "fx": intr.fx, "fy": intr.fy, "cx": intr.cx, "cy": intr.cy,
            "camera_to_base_wxyz": [float(v) for v in matrix_to_wxyz(cam_T_base[:3, :3])],
            "camera_to_base_m": [float(v) for v in cam_T_base[:3, 3]],
            "colors": {"sections": list(SECTION_COLORS), "reference": REFERENCE_COLOR,
                       "estimate": ESTIMATE_COLOR}}))
        # A file that cannot be written, or a port that is taken, is refused before the run
        # starts: wait for the writer's word (its start-up, some 0.3 s, beside the run's own).
        opened = None
        while opened is None and not self._replies.ended:
            for reply in self._replies.poll(1.0):
                if reply[0] in ("ready", "failed"):
                    opened = reply
        if opened is None or opened[0] == "failed":
            what, why = (opened[1], opened[2]) if opened else ("file", "the writer did not start")
            self._finish()
            if what == "port":
                raise ConfigError(f"--foxglove-port: {live_port}: {why}")
            raise OSError(f"run.mcap: {path}: {why}")
        self.live_port = opened[1]

    @classmethod
    def for_loop(cls, path: Path | None, model: RobotModel, record, clock,
                 live_port: int | None = None, gripper=None) -> RunMcap:
        """For a loop on clock (app.control.clock): on a simulated one the times start at
        SIMULATED_EPOCH_S and the loop waits for the writer; on the wall clock they are Unix
        time and a cycle never waits. record: the [record] table (app.config.record);
        gripper: the run's (drivers.interfaces.Gripper) or None: its state goes in /servo."""
        real_time = getattr(clock, "real_time", True)
        return cls(path, model, time.time() - clock.now() if real_time else SIMULATED_EPOCH_S,
                   wait_when_behind=not real_time, live_port=live_port,
                   depth_hz=record.depth_hz, jpeg_quality=record.jpeg_quality, gripper=gripper)

    def set_scene(self, reference_bend: np.ndarray | None = None,
                  goal_base_m: np.ndarray | None = None, obstacles=()) -> None:
        """What /robot/shape shows beside the estimate from now on: the reference shape's bend
        (N, 3), the goal (3,) m and the obstacles (core.obstacles.Obstacle meshes), all in the
        robot's base frame."""
        reference = None if reference_bend is None else backbone_points(
            np.array(reference_bend, float), 16)
        goal = None if goal_base_m is None else np.array(goal_base_m, float).reshape(3)
        tris = [(o.name, np.asarray(o.mesh.triangles, float)) for o in obstacles]
        with self._lock:
            self._send_if_open(("scene", reference, goal, tris))

    def add(self, record: CycleRecord, true_backbone_m: np.ndarray | None = None,
            true_motor_m: np.ndarray | None = None) -> None:
        """From the loop's listener: handed to the writer. true_backbone_m: (M, 3) the
        simulated robot's backbone in the base frame (the truth), or None; true_motor_m: (N, T)
        where its motors are (what servos would report), into /servo as true_motor_m: both
        for identification and review, never the controller's."""
        with self._lock:
            slot = self._take_slot()
            if slot is None:
                self.dropped += 1
                return
            message = self._cycle_message(record, true_backbone_m, slot)
            if true_motor_m is not None:
                message["servo"]["true_motor_m"] = _list(true_motor_m)
            self._send_if_open(("cycle", slot, message))

    def event(self, time_s: float, text: str, error: bool = False) -> None:
        """An event in /events beside the mode changes: an operator's action (who pressed
        what), a waypoint switch, a gripper action. time_s: on the loop's clock."""
        with self._lock:
            self._send_if_open(("event", time_s, text, error))

    def close(self) -> None:
        """Finish the file (the writer's last chunks, its index) and end the writer."""
        with self._lock:
            if self._closed:
                return
            self._closing = True
            self._send_if_open(("close",))
            deadline = time.monotonic() + CLOSE_TIMEOUT_S
            while not self._replies.ended and time.monotonic() < deadline:
                self._handle(self._replies.poll(1.0))
            if not self._replies.ended:
                self.error = self.error or "run.mcap: the writer did not finish in time"
            self._finish()

    # ------------------------------------------------------------------ the run's side

    def _finish(self) -> None:
        self._closed = True
        try:
            self._process.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.wait()
        self._stderr.join(2.0)                  # its last lines (a failed close) read
        for fd in (self._to_writer, self._replies.fd):
            os.close(fd)
        self._frames.close()

    def _send_if_open(self, message) -> None:
        if self._closed or self._replies.ended:
            return
        try:
            wire.send_message(self._to_writer, message)
        except OSError as exc:          # the writer has died: its pipe is closed
            self._writer_gone(exc)

    def _watch_stderr(self) -> None:
        for raw in self._process.stderr:
            line = raw.decode(errors="replace").rstrip()
            if line.startswith(MCAP_WRITE_ERROR):
                if self.error is None:
                    self.error = f"run.mcap: writing failed: {line[len(MCAP_WRITE_ERROR):]}"
                    print(self.error, file=sys.stderr, flush=True)
                else:
                    self.write_errors_hidden += 1
            else:
                print(line, file=sys.stderr, flush=True)

    def _writer_gone(self, exc: Exception | None = None) -> None:
        code = self._process.poll()
        self.error = self.error or (f"run.mcap: the writer process ended (exit {code})"
                                    + ("" if exc is None else f": {exc}"))

    def _handle(self, replies: list) -> None:
        for reply in replies:
            if reply[0] == "free":
                self._free.append(reply[1])
            elif reply[0] == "error":
                self.error = self.error or reply[1]     # the first error is the cause
        if self._replies.ended and not self._closing:
            self._writer_gone()

    def _take_slot(self) -> int | None:
        """A free frame slot; on a simulated clock wait for one, else None when none is."""
        self._handle(self._replies.poll(0.0))
        while not self._free and self._wait and not self._replies.ended:
            self._handle(self._replies.poll(1.0))
        if self._replies.ended:
            return None
        return self._free.pop() if self._free else None

    def _cycle_message(self, rec: CycleRecord, truth_m, slot: int) -> dict:
        """What the writer needs of a cycle; its frames copied into the slot."""
        color_in_slot = depth_in_slot = False
        inline = {}
        if rec.color_bgr is not None:
            if rec.color_bgr.shape == self._frames.color.shape[1:]:
                self._frames.color[slot] = rec.color_bgr
                color_in_slot = True
            else:                      # not the camera's size: sent as it is
                inline["color_bgr"] = np.ascontiguousarray(rec.color_bgr)
        # (depth_hz 0: none; inf - inf would let the first frame through)
        if rec.depth_raw is not None and np.isfinite(self._depth_period_s) and \
                rec.time_s - self._last_depth_s >= self._depth_period_s - 1e-9:
            self._last_depth_s = rec.time_s       # at most depth_hz, whatever the jitter
            if rec.depth_raw.shape == self._frames.depth.shape[1:]:
                self._frames.depth[slot] = rec.depth_raw
                depth_in_slot = True
            else:
                inline["depth_raw"] = np.ascontiguousarray(rec.depth_raw, "<u2")
        corners = None if rec.marker_corners is None else np.asarray(rec.marker_corners,
                                                                     float)
        return {"time_s": rec.time_s, "mode": rec.mode.value, "message": rec.message,
                "servo": servo_message(rec, self.gripper), "marker_corners": corners,
                "reference": None if rec.reference is None else np.asarray(rec.reference,
                                                                           float),
                "estimate_px": backbone_pixels(self._model, rec.estimated_bend),
                "estimate_m": backbone_points(rec.estimated_bend, 16),
                "truth_m": None if truth_m is None else np.asarray(truth_m, float),
                "color_in_slot": color_in_slot, "depth_in_slot": depth_in_slot, **inline}


def _list(a) -> list | None:
    return None if a is None else np.asarray(a, float).tolist()


def servo_message(rec: CycleRecord, gripper=None) -> dict:
    """The /servo message of a cycle (JSON: NaN written as null). estimated_arcs: a section a
    row, [length m, curvature 1/m, bending direction rad]; gripper_closed: None without one."""
    err_px, err_mm = section_errors(rec)
    length, curvature, direction = arc_from_bend(np.asarray(rec.estimated_bend, float))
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
        "estimated_arcs": np.stack([length, curvature, direction], axis=1).tolist(),
        "gripper_closed": None if gripper is None else bool(gripper.closed),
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
