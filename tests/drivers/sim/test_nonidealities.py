"""What a lab's hardware adds to the simulation: motor deadband, backlash, camera latency, jitter
and dropped frames, markers partly occluded."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.config import load_config
from app.config.robot_model import model_from_config
from app.control.clock import SimClock
from app.devices.sim import make_sim_devices
from core.perception import make_detector, observe
from drivers.sim.motors import motor_step, play
from drivers.sim.pcc_plant import PccPlant, SimRobotParams

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock

moves = st.lists(st.floats(0.08, 0.2), min_size=1, max_size=30)


@settings(max_examples=60, deadline=None)
@given(moves, st.floats(0.0, 0.005))
def test_play_keeps_the_tendon_within_half_the_gap_and_still_inside_it(path, backlash):
    tendon = np.array([path[0]])
    for x in path[1:]:
        motor = np.array([x])
        new = play(tendon, motor, backlash)
        assert abs(new[0] - x) <= backlash / 2 + 1e-15
        if abs(tendon[0] - x) <= backlash / 2:         # inside the gap: the tendon stays
            assert new[0] == tendon[0]
        tendon = new


def test_a_reversing_motor_travels_the_backlash_before_the_tendon_moves():
    p = SimRobotParams(sections=1, actuator_time_constant_s=0.0, tendon_backlash_m=0.002)
    world = PccPlant(p, np.full((1, 3), 0.12))
    world.set_setpoint(np.full((1, 3), 0.13))
    world.advance_to(2.0)
    np.testing.assert_allclose(world.lengths_m, 0.129)          # pulled from the gap's edge
    world.set_setpoint(np.full((1, 3), 0.1285))                 # back by less than the gap
    world.advance_to(4.0)
    np.testing.assert_allclose(world.motor_m, 0.1285)
    np.testing.assert_allclose(world.lengths_m, 0.129)          # the tendon did not move


def test_a_motor_with_a_deadband_stops_short_and_ignores_small_steps():
    out = motor_step(np.full((1, 3), 0.1), np.full((1, 3), 0.11), 10.0, 0.0, 1.0, 0.08, 0.2,
                     deadband_m=0.001)
    np.testing.assert_allclose(out, 0.109)
    still = motor_step(out, out + 0.0008, 10.0, 0.0, 1.0, 0.08, 0.2, deadband_m=0.001)
    np.testing.assert_array_equal(still, out)


def devices(**sim):
    cfg = load_config(None)
    cfg.sim = dataclasses.replace(cfg.sim, **sim)
    model = model_from_config(cfg)
    clock = SimClock()
    return make_sim_devices(cfg, model, clock.now), clock, model


def test_latency_and_jitter_stamp_frames_at_their_capture_and_show_the_world_then():
    dev, clock, _ = devices(camera_latency_s=0.04, camera_jitter_s=0.02)
    dev.plant.set_setpoint(np.full((2, 3), 0.2))       # moving at the motors' speed
    delays = []
    for k in range(1, 30):
        clock.sleep_until(k * 0.1)                      # a cycle: read, then command
        frame = dev.camera.read(0.1)
        delays.append(clock.now() - frame.timestamp_s)
        assert dev.plant.time_s == frame.timestamp_s   # the world rendered at the capture
        dev.actuator.command(dev.actuator.accepted())   # the command advances it to now
    delays = np.array(delays)
    assert np.all((delays >= 0.04 - 1e-12) & (delays <= 0.06 + 1e-12))
    assert delays.std() > 0.003                          # jitter, not a constant delay


def test_dropped_frames_come_at_their_rate_and_are_counted():
    dev, clock, _ = devices(camera_drop_rate=0.2, seed=3)
    got = []
    for k in range(200):
        clock.sleep_until(k * 0.1)
        got.append(dev.camera.read(0.1) is not None)
    dropped = 200 - sum(got)
    assert 20 <= dropped <= 60 and dev.camera.health()["frames dropped"] == dropped


def test_an_occluded_marker_is_not_found_while_the_other_is():
    dev, clock, model = devices(marker_occlusion_rate=1.0, image_noise_std=0.0)
    detector = make_detector()
    seen = []
    for k in range(20):
        clock.sleep_until(k * 0.1)
        f = dev.camera.read(0.1)
        obs = observe(f.color_bgr, f.depth_raw, f.depth_scale_m, 2, detector, model.intrinsics)
        seen.append(obs.visible)
    seen = np.array(seen)
    # Every frame loses one marker (the cable crosses one of the two), never both.
    assert np.all(seen.sum(axis=1) == 1)
    assert seen[:, 0].any() and seen[:, 1].any()
