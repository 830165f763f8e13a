"""The camera read that keeps its deadline (app.devices.deadline_camera): a frame that came back
after its read gave up is used by the next read while it is young enough, and never when not."""

import threading
import time

import numpy as np

from app.devices.deadline_camera import DeadlineCamera
from drivers.interfaces import Frame


class SlowCamera:
    """Each read takes delay_s and returns a frame captured when it returns (on time.monotonic)."""

    def __init__(self):
        self.delay_s = 0.0
        self.reads = 0
        self.lock = threading.Lock()

    def read(self, timeout_s):
        time.sleep(self.delay_s)
        with self.lock:
            self.reads += 1
        return Frame(time.monotonic(), np.zeros((2, 2, 3), np.uint8), np.zeros((2, 2), np.uint16),
                     0.001, None)

    def health(self):
        return {}

    def close(self):
        pass


def test_a_late_frame_is_used_by_the_next_read_while_young_and_dropped_when_stale():
    slow = SlowCamera()
    camera = DeadlineCamera(slow, time.monotonic, max_age_s=0.15)
    slow.delay_s = 0.08
    assert camera.read(0.03) is None                 # late: the loop holds this cycle
    time.sleep(0.07)                                 # ... and the read finishes meanwhile
    frame = camera.read(0.03)
    # At once: a new read would take 80 ms, past this read's 30 ms.
    assert frame is not None and slow.reads == 1 and camera.late_frames_used == 1
    assert time.monotonic() - frame.timestamp_s < 0.15

    stale = DeadlineCamera(slow, time.monotonic, max_age_s=0.02)
    assert stale.read(0.03) is None
    time.sleep(0.1)                                  # finished, and older than 20 ms now
    slow.delay_s = 0.0
    asked = time.monotonic()
    frame = stale.read(0.05)
    assert frame is not None and frame.timestamp_s >= asked    # a new one
    assert stale.late_frames_dropped == 1 and stale.late_frames_used == 0
    assert "late frames used / dropped" in stale.health()
    camera.close()
    stale.close()


def test_close_waits_for_a_read_still_in_the_driver_before_closing_the_camera():
    class Watched(SlowCamera):
        def __init__(self):
            super().__init__()
            self.reading = False
            self.closed_during_read = None

        def read(self, timeout_s):
            self.reading = True
            try:
                return super().read(timeout_s)
            finally:
                self.reading = False

        def close(self):
            self.closed_during_read = self.reading

    slow = Watched()
    slow.delay_s = 0.2
    camera = DeadlineCamera(slow, time.monotonic, max_age_s=0.15)
    assert camera.read(0.02) is None                 # the read is still in the driver
    camera.close()
    assert slow.closed_during_read is False
    assert not camera._worker.is_alive()
