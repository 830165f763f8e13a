"""Implausible observations are rejected for the cycle, counted, and move nothing: a depth of
65535 or 1 mm at a marker, a second marker with the robot's id, a one-frame 5 cm jump."""

import dataclasses

import cv2
import numpy as np
import pytest

from app.control.loop import Mode
from core.observation_gates import DEPTH_RANGE, DUPLICATE, JUMP
from core.perception import make_detector
from tests.app.control.conftest import make_loop, run

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock


class Tampered:
    """The simulated camera, with one frame changed by `tamper(frame) -> frame`."""

    def __init__(self, camera):
        self.camera = camera
        self.tamper = None

    def __getattr__(self, name):
        return getattr(self.camera, name)

    def read(self, timeout_s):
        frame = self.camera.read(timeout_s)
        if self.tamper is not None and frame is not None:
            frame, self.tamper = self.tamper(frame), None
        return frame


def marker_box(frame, marker_id):
    corners, ids, _ = make_detector().detectMarkers(frame.color_bgr)
    c = corners[list(ids.ravel()).index(marker_id)].reshape(4, 2)
    x0, y0 = np.floor(c.min(axis=0)).astype(int) - 4
    x1, y1 = np.ceil(c.max(axis=0)).astype(int) + 4
    return x0, y0, x1, y1


def with_depth(value):
    def tamper(frame):
        x0, y0, x1, y1 = marker_box(frame, 1)
        depth = frame.depth_raw.copy()
        depth[y0:y1, x0:x1] = value
        return dataclasses.replace(frame, depth_raw=depth)
    return tamper


def with_second_marker(frame):
    x0, y0, x1, y1 = marker_box(frame, 1)
    color, depth = frame.color_bgr.copy(), frame.depth_raw.copy()
    color[y0:y1, x0 + 200:x1 + 200] = color[y0:y1, x0:x1]
    depth[y0:y1, x0 + 200:x1 + 200] = depth[y0:y1, x0:x1]
    return dataclasses.replace(frame, color_bgr=color, depth_raw=depth)


def shifted(pixels):
    def tamper(frame):
        m = np.float32([[1, 0, pixels], [0, 1, 0]])
        h, w = frame.depth_raw.shape
        return dataclasses.replace(
            frame, color_bgr=cv2.warpAffine(frame.color_bgr, m, (w, h)),
            depth_raw=cv2.warpAffine(frame.depth_raw, m, (w, h), flags=cv2.INTER_NEAREST))
    return tamper


@pytest.mark.parametrize("tamper, reason, settings", [
    (with_depth(65535), DEPTH_RANGE, {}), (with_depth(1), DEPTH_RANGE, {}),
    # A twin away from the robot's marker is outside its search window: it is seen by the
    # periodic full-frame search, here on the tampered frame (frames 0, 5, 10, ...).
    (with_second_marker, DUPLICATE, {"full_frame_every": 5}),
    (shifted(65), JUMP, {}),               # 65 px at 0.7 m: about 5 cm in one frame
])
def test_implausible_marker_is_rejected_counted_and_moves_nothing(tamper, reason, settings):
    loop, clock, dev, ref = make_loop(**settings)
    loop.camera = Tampered(loop.camera)
    loop.submit("set_reference", ref)
    loop.submit("start")
    recs = run(loop, clock, 5)
    assert recs[-1].mode is Mode.RUNNING and recs[-1].commanded
    loop.camera.tamper = tamper
    rec = run(loop, clock, 1, start=5)[0]
    assert reason in rec.rejected, rec.rejected
    assert rec.rejections[reason] >= 1
    assert not rec.commanded and rec.mode is Mode.RUNNING          # held for this cycle
    assert "rejected" in rec.message
    # Held where the tendons are: no step toward what the bad marker suggested.
    np.testing.assert_allclose(dev.actuator.accepted(), dev.plant.lengths_m, atol=1e-9)
    after = run(loop, clock, 3, start=6)
    assert after[-1].commanded and all(r is None for r in after[-1].rejected)


def test_no_rejections_in_a_clean_run():
    loop, clock, dev, ref = make_loop()
    loop.submit("set_reference", ref)
    loop.submit("start")
    recs = run(loop, clock, 55)     # (this reference hides marker 0 behind the body later)
    assert recs[-1].mode is Mode.RUNNING and all(r.commanded for r in recs[1:])
    assert sum(recs[-1].rejections.values()) == 0


class Twinned(Tampered):
    """A second marker 1 in view from some frame on."""

    def read(self, timeout_s):
        frame = self.camera.read(timeout_s)
        return with_second_marker(frame) if self.tamper and frame is not None else frame


def test_a_twin_that_stays_in_view_is_rejected_from_the_next_full_search_on():
    loop, clock, dev, ref = make_loop(full_frame_every=10)
    loop.camera = Twinned(loop.camera)
    loop.submit("set_reference", ref)
    loop.submit("start")
    run(loop, clock, 3)
    loop.camera.tamper = True
    recs = run(loop, clock, 12, start=3)
    flagged = [k for k, r in enumerate(recs) if DUPLICATE in r.rejected]
    # The robot's own marker is tracked in its window until the full search at frame 10 ...
    assert flagged and flagged[0] == 10 - 3 and all(r.commanded for r in recs[:flagged[0]])
    # ... which flags both; from then on the whole frame is searched, every frame, and holds.
    assert flagged == list(range(flagged[0], len(recs)))
    assert all(r.full_frame_search and not r.commanded for r in recs[flagged[0]:])
