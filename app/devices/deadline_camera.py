"""A camera whose read() keeps its deadline even when the driver's does not.

The driver's read runs on a worker thread; the loop waits for it at most timeout_s and gets None
(no frame: the loop holds and faults) if it has not returned. A read still stuck is not
started again: later calls wait on the same one. An exception from the driver is raised in the
caller. The worker starts on the first read, from the control thread, so that it inherits that
thread's real-time scheduling. Used on the wall clock (the app, hardware runs); a simulated
clock has no deadline to keep.

A read that came back late, after its caller had given up, is the driver's newest frame: the
next read returns it at once if it is still young enough for the loop (max_age_s on the loop's
clock), else it is dropped (counted) and a new read is started.
"""

from __future__ import annotations

import threading

from drivers.interfaces import Frame


class DeadlineCamera:
    def __init__(self, camera, now=None, max_age_s: float | None = None):
        """now, max_age_s: the loop's clock and the oldest frame it uses (None: a late frame is
        never kept)."""
        self.camera = camera
        self._now = now
        self._max_age_s = max_age_s
        self.late_frames_used = 0
        self.late_frames_dropped = 0
        self._cond = threading.Condition()
        self._asked: float | None = None      # the timeout of the read asked for, if any
        self._busy = False
        self._result: tuple | None = None     # (frame, exception) of the last finished read
        self._worker: threading.Thread | None = None
        self._halt = False

    def __getattr__(self, name):
        return getattr(self.camera, name)

    def read(self, timeout_s: float) -> Frame | None:
        with self._cond:
            if self._worker is None:
                self._worker = threading.Thread(target=self._work, name="camera-read",
                                                daemon=True)
                self._worker.start()
            if not self._busy and self._result is not None:   # finished after a read gave up
                frame, error = self._result
                if error is None and not self._young(frame):
                    self._result = None          # too old, or an empty read: read anew
                    self.late_frames_dropped += frame is not None
                else:
                    self.late_frames_used += error is None
            if not self._busy and self._result is None:
                self._busy, self._asked = True, timeout_s
                self._cond.notify_all()
            if not self._cond.wait_for(lambda: self._result is not None, timeout_s):
                return None              # the driver is late: no frame this cycle
            (frame, error), self._result = self._result, None
        if error is not None:
            raise error
        return frame

    def _young(self, frame: Frame | None) -> bool:
        return (frame is not None and self._now is not None and self._max_age_s is not None
                and self._now() - frame.timestamp_s <= self._max_age_s)

    def health(self) -> dict:
        out = dict(self.camera.health())
        if self.late_frames_used or self.late_frames_dropped:
            out["late frames used / dropped"] = (f"{self.late_frames_used} / "
                                                 f"{self.late_frames_dropped}")
        return out

    def _work(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._asked is not None or self._halt)
                if self._halt:
                    return
                timeout, self._asked = self._asked, None
            try:
                result = (self.camera.read(timeout), None)
            except Exception as exc:  # noqa: BLE001 - handed to the caller
                result = (None, exc)
            with self._cond:
                self._result, self._busy = result, False
                self._cond.notify_all()

    def close(self, join_timeout_s: float = 2.0) -> None:
        """End the worker, wait for a read still in the driver (at most join_timeout_s), then
        close the camera: a driver's close under its own read may free what the read still
        uses (a RealSense pipeline's frames). A read stuck past that is ended by the close (the
        driver's read returns or raises once its device is closed), and waited for again."""
        with self._cond:
            self._halt = True
            self._cond.notify_all()
        worker = self._worker
        if worker is not None:
            worker.join(join_timeout_s)
        try:
            self.camera.close()
        finally:
            if worker is not None and worker.is_alive():
                worker.join(join_timeout_s)
