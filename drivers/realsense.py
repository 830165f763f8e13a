"""Intel RealSense RGB-D camera (D435i and kin) through pyrealsense2: live, or replaying a
recording (.db3, as RealSense Viewer and pyrealsense2 2.59 write) through the same pipeline.

Colour (bgr8) and depth (z16) streams, depth aligned to colour (rs.align), the depth scale
read from the sensor, the intrinsics from the colour stream. A capture thread waits for frame
sets and keeps only the newest one, so a slow loop never reads seconds-old images from a queue.
Frame timestamps are mapped onto the loop's clock: exactly, where the camera stamps frames in
system time (global time); otherwise, and for a replay, by the smallest arrival-minus-capture
offset seen so far, so that a recording made yesterday is as fresh as it plays.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable

import numpy as np

from core.camera_model import Intrinsics
from drivers.interfaces import DeviceError, DeviceLifecycle, Frame


def import_sdk():
    """pyrealsense2, imported only when a RealSense camera or a replay is configured."""
    try:
        import pyrealsense2 as rs
    except ImportError as exc:
        raise DeviceError("the RealSense driver needs pyrealsense2: "
                          "pip install -e '.[realsense]'") from exc
    return rs


class ClockMapping:
    """Device timestamps (s) -> the loop's clock (s). offset = arrival - capture, minimised over
    the frames of the last window_s: the smallest delivery delay is the closest to the truth,
    and a window (rather than every frame ever) lets the offset follow a device clock that runs
    slower or faster than the host's (a crystal's 100 ppm is 6 ms a minute). A device clock
    that jumps back (a replay starting over, a camera reset) starts a new mapping."""

    def __init__(self, window_s: float = 2.0):
        self.window_s = window_s
        self.offset_s: float | None = None
        self._last_device_s: float | None = None
        self._recent: deque[tuple[float, float]] = deque()    # (arrival, offset)

    def to_loop(self, device_s: float, arrival_loop_s: float) -> float:
        if self._last_device_s is not None and device_s < self._last_device_s:
            self._recent.clear()
        self._last_device_s = device_s
        offset = arrival_loop_s - device_s
        # A monotonic deque: the window's minimum is at its left end.
        while self._recent and self._recent[-1][1] >= offset:
            self._recent.pop()
        self._recent.append((arrival_loop_s, offset))
        while self._recent[0][0] < arrival_loop_s - self.window_s:
            self._recent.popleft()
        self.offset_s = self._recent[0][1]
        return device_s + self.offset_s


class RealSenseCamera(DeviceLifecycle):
    """Implements drivers.interfaces.Camera. `now` is the loop's clock."""

    def __init__(self, now: Callable[[], float], *, width: int = 1280, height: int = 720,
                 fps: int = 30, serial: str = "", replay_path: str | None = None,
                 repeat: bool = False):
        self._now = now
        self.width, self.height, self.fps = width, height, fps
        self.serial = serial
        self.replay_path = replay_path
        self.repeat = repeat
        self._rs = None
        self._pipeline = None
        self._intrinsics: Intrinsics | None = None
        self.depth_scale_m = 0.001
        self._cond = threading.Condition()
        self._latest: Frame | None = None
        self._served_time: float | None = None
        self._arrivals: deque[float] = deque(maxlen=60)
        self._ended: str | None = None
        self._halt = threading.Event()
        self._thread: threading.Thread | None = None
        self._mapping = ClockMapping()
        self.frames = 0

    @property
    def name(self) -> str:
        if self.replay_path:
            return f"replay of {self.replay_path}"
        return f"RealSense {self.serial or '(the only one)'}"

    @property
    def intrinsics(self) -> Intrinsics:
        if self._intrinsics is None:
            raise DeviceError(f"{self.name}: not connected")
        return self._intrinsics

    # ------------------------------------------------------------------ lifecycle

    def connect(self) -> None:
        if self._pipeline is not None:
            return
        rs = self._rs = import_sdk()
        pipeline = rs.pipeline()
        config = rs.config()
        if self.replay_path:
            config.enable_device_from_file(self.replay_path, repeat_playback=self.repeat)
        else:
            if self.serial:
                config.enable_device(self.serial)
            config.enable_stream(rs.stream.color, self.width, self.height, rs.format.bgr8,
                                 self.fps)
            config.enable_stream(rs.stream.depth, self.width, self.height, rs.format.z16,
                                 self.fps)
        try:
            profile = pipeline.start(config)
        except RuntimeError as exc:
            raise DeviceError(f"{self.name}: cannot start: {exc}") from exc
        try:
            color = profile.get_stream(rs.stream.color).as_video_stream_profile()
            intr = color.get_intrinsics()
            self._intrinsics = Intrinsics(intr.width, intr.height, intr.fx, intr.fy, intr.ppx,
                                          intr.ppy)
            self.depth_scale_m = float(profile.get_device().first_depth_sensor()
                                       .get_depth_scale())
            profile.get_stream(rs.stream.depth)
        except RuntimeError as exc:
            pipeline.stop()
            raise DeviceError(f"{self.name}: needs a colour and a depth stream ({exc})") from exc
        self._pipeline = pipeline
        self._align = rs.align(rs.stream.color)
        self._halt.clear()
        self._thread = threading.Thread(target=self._capture, name="realsense-capture",
                                        daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._halt.set()
        if self._thread is not None:
            self._thread.join(2.0)
            self._thread = None
        if self._pipeline is not None:
            try:
                self._pipeline.stop()
            except RuntimeError:
                pass
            self._pipeline = None

    # ------------------------------------------------------------------ capture

    def _capture(self) -> None:
        rs = self._rs
        while not self._halt.is_set():
            try:
                ok, frames = self._pipeline.try_wait_for_frames(200)
            except RuntimeError as exc:
                self._end(f"the camera stopped ({exc})")
                return
            if not ok:
                if self.replay_path and not self.repeat and self._playback_done():
                    self._end("the recording ended")
                    return
                continue
            # Both clocks read together, before the alignment: its time is not the frame's age.
            arrival, arrival_wall = self._now(), time.time()
            try:
                frames = self._align.process(frames)
                color = frames.get_color_frame()
                depth = frames.get_depth_frame()
                if not color or not depth:
                    continue
                color_bgr = np.asanyarray(color.get_data()).copy()
                depth_raw = np.asanyarray(depth.get_data()).copy()
                device_s = color.get_timestamp() * 1e-3
                global_time = (color.get_frame_timestamp_domain()
                               == rs.timestamp_domain.global_time)
            except RuntimeError:
                continue
            if global_time and not self.replay_path:
                stamp = arrival - (arrival_wall - device_s)
            else:
                stamp = self._mapping.to_loop(device_s, arrival)
            frame = Frame(stamp, color_bgr, depth_raw, self.depth_scale_m, self._intrinsics)
            with self._cond:
                self._latest = frame
                self._arrivals.append(arrival)
                self.frames += 1
                self._cond.notify_all()

    def _playback_done(self) -> bool:
        try:
            playback = self._pipeline.get_active_profile().get_device().as_playback()
            return playback.current_status() == self._rs.playback_status.stopped
        except RuntimeError:
            return True

    def _end(self, why: str) -> None:
        with self._cond:
            self._ended = why
            self._cond.notify_all()

    def read(self, timeout_s: float) -> Frame | None:
        """The newest frame not yet returned, waiting up to timeout_s; None if none came."""
        deadline = time.monotonic() + max(0.0, timeout_s)
        with self._cond:
            while True:
                latest = self._latest
                if latest is not None and latest.timestamp_s != self._served_time:
                    self._served_time = latest.timestamp_s
                    return latest
                if self._ended is not None:
                    return None
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                self._cond.wait(remaining)

    @property
    def ended(self) -> str | None:
        """Why the stream ended (a replay at its end, a camera that failed), or None."""
        return self._ended

    def health(self) -> dict:
        with self._cond:
            arrivals = list(self._arrivals)
            latest = self._latest
        out = {"camera": self.name, "frames": self.frames}
        if len(arrivals) > 1:
            span = arrivals[-1] - arrivals[0]
            out["camera fps"] = (len(arrivals) - 1) / span if span > 0 else 0.0
        if latest is not None:
            out["newest frame (ms old)"] = (self._now() - latest.timestamp_s) * 1e3
        if self._ended:
            out["camera state"] = self._ended
        return out


def list_devices() -> list[dict]:
    """The RealSense devices connected (name, serial, firmware)."""
    rs = import_sdk()
    found = []
    for dev in rs.context().query_devices():
        def info(key, dev=dev):
            return dev.get_info(key) if dev.supports(key) else ""
        found.append({"name": info(rs.camera_info.name),
                      "serial": info(rs.camera_info.serial_number),
                      "firmware": info(rs.camera_info.firmware_version)})
    return found
