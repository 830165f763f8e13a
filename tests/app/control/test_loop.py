"""Safety of the one control loop: Stop wins, stale or missing frames, lost markers, exceptions."""

import numpy as np
import pytest

from app.control.loop import LoopSettings, Mode
from tests.app.control.conftest import make_loop, run

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock


def test_start_needs_a_reference():
    loop, clock, _, _ = make_loop()
    loop.submit("start")
    rec = run(loop, clock, 1)[0]
    assert rec.mode is Mode.IDLE and "reference" in rec.message


def test_stop_wins_over_start_in_the_same_batch_and_holds():
    loop, clock, dev, ref = make_loop()
    loop.submit("set_reference", ref)
    loop.submit("start")
    run(loop, clock, 10)
    loop.submit("stop")
    loop.submit("start")
    rec = run(loop, clock, 1, start=10)[0]
    assert rec.mode is Mode.HOLDING and not rec.commanded
    held = dev.actuator.accepted()
    run(loop, clock, 10, start=11)
    np.testing.assert_array_equal(dev.actuator.accepted(), held)
    # ... and the tendons really stop where they were.
    np.testing.assert_allclose(dev.plant.lengths_m, held, atol=1e-9)


def test_camera_that_stops_faults_and_holds_until_the_operator_starts():
    loop, clock, dev, ref = make_loop()
    loop.submit("set_reference", ref)
    loop.submit("start")
    run(loop, clock, 5)
    dev.camera.stop_after_frames = 0
    recs = run(loop, clock, 3, start=5)
    # Two reads without a frame hold the tendons, the third (missed_frames_limit) faults.
    assert [r.mode for r in recs] == [Mode.RUNNING, Mode.RUNNING, Mode.FAULT]
    assert not any(r.commanded for r in recs)
    assert "holding this cycle" in recs[0].message and "camera" in recs[2].message
    held = dev.actuator.accepted()
    np.testing.assert_allclose(held, dev.plant.motor_m)      # held where the motors were
    dev.camera.stop_after_frames = None      # the camera comes back ...
    recs = run(loop, clock, 5, start=8)
    assert all(r.mode is Mode.FAULT and not r.commanded for r in recs)   # ... nothing resumes
    np.testing.assert_array_equal(dev.actuator.accepted(), held)
    loop.submit("start")
    assert run(loop, clock, 1, start=13)[0].mode is Mode.RUNNING


def test_a_dropped_frame_holds_one_cycle_and_the_run_goes_on():
    loop, clock, dev, ref = make_loop()
    loop.submit("set_reference", ref)
    loop.submit("start")
    run(loop, clock, 5)
    dev.camera.stop_after_frames = dev.camera._frames       # one read gets nothing ...
    rec = run(loop, clock, 1, start=5)[0]
    assert rec.mode is Mode.RUNNING and not rec.commanded and "1 of 3" in rec.message
    dev.camera.stop_after_frames = None                     # ... the next one a frame
    rec = run(loop, clock, 1, start=6)[0]
    assert rec.mode is Mode.RUNNING and rec.commanded


def test_stale_frame_faults():
    loop, clock, dev, ref = make_loop()
    loop.submit("set_reference", ref)
    loop.submit("start")
    run(loop, clock, 3)
    real_read = dev.camera.read

    def old_frame(timeout):
        f = real_read(timeout)
        return type(f)(f.timestamp_s - 0.5, f.color_bgr, f.depth_raw, f.depth_scale_m, f.intrinsics)

    dev.camera.read = old_frame
    rec = run(loop, clock, 1, start=3)[0]
    assert rec.mode is Mode.FAULT and "stale" in rec.message


def test_lost_marker_holds_then_faults_after_timeout():
    loop, clock, dev, ref = make_loop(marker_loss_timeout_s=0.5)
    loop.submit("set_reference", ref)
    loop.submit("start")
    run(loop, clock, 3)
    real_read = dev.camera.read

    def covered(timeout):
        f = real_read(timeout)
        img = f.color_bgr.copy()
        img[:, :] = 128                      # someone's hand in front of the robot
        return type(f)(f.timestamp_s, img, f.depth_raw, f.depth_scale_m, f.intrinsics)

    dev.camera.read = covered
    first = run(loop, clock, 1, start=3)[0]
    assert first.mode is Mode.RUNNING and not first.commanded and "not seen" in first.message
    recs = run(loop, clock, 8, start=4)
    assert recs[-1].mode is Mode.FAULT and "lost" in recs[-1].message
    assert not any(r.commanded for r in recs)


def test_exception_in_the_cycle_faults_and_holds():
    loop, clock, dev, ref = make_loop()
    loop.submit("set_reference", ref)
    loop.submit("start")
    run(loop, clock, 2)

    def broken(timeout):
        raise OSError("USB cable pulled")

    dev.camera.read = broken
    rec = run(loop, clock, 1, start=2)[0]
    assert rec.mode is Mode.FAULT and "USB cable pulled" in rec.message


def test_reference_with_nan_is_refused():
    loop, clock, _, ref = make_loop()
    bad = ref.copy()
    bad[0, 0] = np.nan
    loop.submit("set_reference", bad)
    loop.submit("start")
    rec = run(loop, clock, 1)[0]
    assert rec.reference is None and rec.mode is Mode.IDLE


def test_a_frozen_camera_faults_at_once():
    loop, clock, dev, ref = make_loop()
    loop.submit("set_reference", ref)
    loop.submit("start")
    recs = run(loop, clock, 3)
    assert recs[-1].mode is Mode.RUNNING
    real_read = dev.camera.read
    frozen = []

    def same_frame(timeout):
        if not frozen:
            frozen.append(real_read(timeout))
        return frozen[0]

    dev.camera.read = same_frame
    run(loop, clock, 1, start=3)
    rec = run(loop, clock, 1, start=4)[0]
    assert rec.mode is Mode.FAULT and "gave before" in rec.message


def test_the_configured_law_runs_in_the_loop():
    from app.config import loads_config

    cfg = loads_config("[controller]\nlaw = 'broyden'\n[reference]\n"
                       "tendon_lengths_m = [[0.12, 0.16, 0.15], [0.16, 0.12, 0.14]]\n")
    assert LoopSettings.from_config(cfg).law == "broyden"
    loop, clock, dev, ref = make_loop(law="end_effector")
    assert loop._law.name == "end_effector"
    loop.submit("set_reference", ref)
    loop.submit("start")
    # 3 s: later the first section, which this law does not servo, may turn its marker away.
    recs = run(loop, clock, 30)
    tip = [np.linalg.norm(r.features[-1, :2] - ref[-1, :2]) for r in (recs[1], recs[-1])]
    assert all(r.mode is Mode.RUNNING for r in recs) and tip[1] < 0.5 * tip[0]


def test_a_marker_missing_when_the_run_starts_holds_before_it_faults():
    loop, clock, dev, ref = make_loop()
    loop.submit("set_reference", ref)
    real_read = dev.camera.read
    covered = {"on": True}

    def first_frames_without_marker_0(timeout):
        f = real_read(timeout)
        if covered["on"]:
            f.color_bgr[:, :] = 128          # nothing to see: both markers unseen
        return f

    dev.camera.read = first_frames_without_marker_0
    loop.submit("start")
    recs = run(loop, clock, 3)
    assert all(r.mode is Mode.RUNNING and not r.commanded for r in recs)
    assert "not seen: holding this cycle" in recs[0].message
    covered["on"] = False
    assert run(loop, clock, 1, start=3)[0].commanded
    covered["on"] = True                      # gone for longer than the timeout: a fault
    recs = run(loop, clock, 12, start=4)
    assert recs[-1].mode is Mode.FAULT and "lost for more than 1 s" in recs[-1].message


def test_a_stop_during_a_fault_keeps_the_fault_on_screen():
    loop, clock, dev, ref = make_loop()
    loop.submit("set_reference", ref)
    loop.submit("start")
    run(loop, clock, 3)
    dev.camera.stop_after_frames = 0
    fault = run(loop, clock, 3, start=3)[-1]
    assert fault.mode is Mode.FAULT
    loop.submit("stop")
    rec = run(loop, clock, 1, start=6)[0]
    assert rec.mode is Mode.FAULT
    assert rec.message == f"{fault.message} (then stopped by the operator)"
    loop.submit("stop")
    assert run(loop, clock, 1, start=7)[0].message == rec.message    # said once


def test_a_fault_latches_the_actuator_until_start():
    loop, clock, dev, ref = make_loop()
    loop.submit("set_reference", ref)
    loop.submit("start")
    run(loop, clock, 3)
    loop.submit("fault", "injected")
    run(loop, clock, 1, start=3)
    assert dev.actuator.command(np.full((2, 3), 0.15)).held
    dev.camera.stop_after_frames = None
    loop.submit("start")
    recs = run(loop, clock, 3, start=4)
    assert recs[-1].mode is Mode.RUNNING and recs[-1].commanded
