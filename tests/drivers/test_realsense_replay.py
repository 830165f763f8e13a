"""The RealSense driver through pyrealsense2, on recordings the tests make with the SDK's own
software device and recorder (tests/drivers/realsense_recording.py)."""

import time

import numpy as np
import pytest

from app.config import loads_config
from app.control.clock import WallClock
from core.perception import make_detector, observe
from drivers.interfaces import DeviceError
from drivers.realsense import ClockMapping, RealSenseCamera
from tests.drivers.realsense_recording import SMALL_CAMERA_TOML, record_simulated_robot


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "robot.db3"
    cfg = loads_config(SMALL_CAMERA_TOML)
    frames = record_simulated_robot(path, cfg, seconds=2.0, fps=15,
                                    target_lengths_m=[[0.12, 0.10, 0.11], [0.09, 0.12, 0.10]])
    return path, frames, cfg


def test_replay_delivers_the_recorded_frames_fresh_and_paced(recording):
    path, frames, cfg = recording
    clock = WallClock()
    camera = RealSenseCamera(clock.now, replay_path=str(path))
    got = []
    with camera:
        intr = camera.intrinsics
        assert (intr.width, intr.height, intr.fx, intr.cx) == (640, 360, 455.0, 320.0)
        assert camera.depth_scale_m == pytest.approx(0.001)
        t0 = time.monotonic()
        while (frame := camera.read(0.5)) is not None:
            got.append((frame, clock.now() - frame.timestamp_s))
        elapsed = time.monotonic() - t0
        assert camera.ended == "the recording ended"
        assert camera.read(0.1) is None
    assert len(got) >= len(frames) - 2                  # newest-only: at most a frame or two lost
    assert 1.5 < elapsed < 3.5                          # paced at 15 fps, not as fast as it reads
    ages = np.array([age for _, age in got])
    assert np.all(ages < 0.05) and np.all(ages > -0.005)   # recorded long ago, fresh as it plays
    # Colour is lossless. Depth was recorded aligned to colour (identity extrinsics, same
    # intrinsics), but rs.align still reprojects it pixel by pixel: a few more holes, and
    # nearest-depth changes along edges; the rest is as recorded.
    index = {f[0].tobytes(): k for k, f in enumerate(frames)}
    for frame, _ in got:
        k = index[frame.color_bgr.tobytes()]
        d0, d1 = frames[k][1].astype(int), frame.depth_raw.astype(int)
        valid = (d0 > 0) & (d1 > 0)
        assert np.mean(d1 == 0) < 0.10
        assert np.mean(np.abs(d1 - d0)[valid] <= 2) > 0.95


def test_markers_seen_in_the_replay_as_in_the_original(recording):
    path, frames, cfg = recording
    detector = make_detector()
    from app.config.robot_model import model_from_config

    intr = model_from_config(cfg).intrinsics
    camera = RealSenseCamera(WallClock().now, replay_path=str(path))
    with camera:
        frame = camera.read(1.0)
    original = observe(frame.color_bgr, frame.depth_raw, 0.001, 2, detector, intr)
    assert original.visible.all()
    k = [f[0].tobytes() for f in frames].index(frame.color_bgr.tobytes())
    direct = observe(frames[k][0], frames[k][1], 0.001, 2, detector, intr)
    np.testing.assert_allclose(original.features[:, :2], direct.features[:, :2], atol=1e-3)
    np.testing.assert_allclose(original.features[:, 2], direct.features[:, 2], atol=5e-3)


def test_missing_recording_is_a_device_error(tmp_path):
    camera = RealSenseCamera(WallClock().now, replay_path=str(tmp_path / "none.db3"))
    with pytest.raises(DeviceError, match="cannot start"):
        camera.connect()
    camera.close()


def test_clock_mapping_takes_the_smallest_delay():
    m = ClockMapping()
    assert m.to_loop(100.0, 5.030) == pytest.approx(5.030)
    assert m.to_loop(100.1, 5.110) == pytest.approx(5.110)   # faster delivery: new offset
    assert m.to_loop(100.2, 5.260) == pytest.approx(5.210)   # a late arrival keeps its age


def test_clock_mapping_follows_a_device_clock_slower_than_the_host():
    """A device clock 300 ppm slow, frames delivered 20-45 ms after capture: over ten minutes the
    mapped capture times stay within the delivery jitter of the truth (a minimum over every
    frame ever would fall 180 ms behind, and every frame would look stale)."""
    import numpy as np

    rng = np.random.default_rng(0)
    m = ClockMapping()
    worst = 0.0
    for k in range(18000):                                   # 30 fps, 10 minutes
        true_capture = k / 30.0
        device_s = 50.0 + true_capture * (1 - 300e-6)
        arrival = true_capture + 0.020 + rng.uniform(0.0, 0.025)
        mapped = m.to_loop(device_s, arrival)
        if k > 300:
            worst = max(worst, abs(mapped - (true_capture + 0.020)))
    assert worst < 0.005


def test_clock_mapping_starts_over_when_the_device_clock_jumps_back():
    m = ClockMapping()
    m.to_loop(100.0, 5.0)
    assert m.to_loop(0.0, 6.0) == pytest.approx(6.0)        # a replay started over


def test_repeated_replay_keeps_delivering_fresh_frames(recording):
    path, frames, cfg = recording
    clock = WallClock()
    camera = RealSenseCamera(clock.now, replay_path=str(path), repeat=True)
    ages = []
    with camera:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 3.0:                  # longer than the 2 s recording
            frame = camera.read(0.5)
            assert frame is not None
            ages.append(clock.now() - frame.timestamp_s)
        assert camera.ended is None
    assert len(ages) > 35 and max(ages) < 0.1


def test_a_run_on_a_replay_that_ends_faults_saying_why(recording):
    from app.config.robot_model import model_from_config
    from app.control.clock import WallClock as Clock
    from app.control.loop import ControlLoop, LoopSettings, Mode
    from app.devices.sim import make_sim_devices

    path, frames, cfg = recording
    model = model_from_config(cfg)
    clock = Clock()
    actuator = make_sim_devices(cfg, model, clock.now).actuator
    camera = RealSenseCamera(clock.now, replay_path=str(path))
    with camera:
        loop = ControlLoop(model, camera, actuator, clock, LoopSettings(rate_hz=10))
        loop.submit("set_reference", model.features_of_lengths(model.retracted_lengths()))
        loop.submit("start")
        t0 = time.monotonic()
        while loop.mode is not Mode.FAULT and time.monotonic() - t0 < 10:
            clock.sleep_until(clock.now() + 0.1)
            loop.step()
    assert loop.mode is Mode.FAULT and loop.message == "no camera frame: the recording ended"


def test_markers_tracked_in_windows_equal_full_frame_on_every_replayed_frame(recording):
    from app.config.robot_model import model_from_config
    from core.marker_tracker import MarkerTracker

    path, frames, cfg = recording
    intr = model_from_config(cfg).intrinsics
    tracker = MarkerTracker(2)
    detector = make_detector()
    camera = RealSenseCamera(WallClock().now, replay_path=str(path))
    windowed = seen = 0
    with camera:
        while (frame := camera.read(0.5)) is not None:
            obs, report = tracker.observe(frame.color_bgr, frame.depth_raw, 0.001, intr)
            full = observe(frame.color_bgr, frame.depth_raw, 0.001, 2, detector, intr)
            assert obs.visible.tolist() == full.visible.tolist()
            assert np.array_equal(np.isfinite(obs.corners), np.isfinite(full.corners))
            both = np.isfinite(full.corners)
            assert np.all(np.abs(obs.corners[both] - full.corners[both]) <= 0.1)
            windowed += not report.full_frame
            seen += 1
    assert seen >= len(frames) - 2 and windowed >= seen - 3
