import dataclasses

import numpy as np
import pytest

from app.config import load_config
from app.config.robot_model import model_from_config
from app.control.clock import SimClock
from app.devices.sim import make_sim_devices
from core.perception import make_detector, observe
from drivers.interfaces import Camera, TendonActuator
from drivers.sim.pcc_plant import PccPlant, SimRobotParams

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock


def test_sim_devices_implement_the_interfaces():
    cfg = load_config(None)
    clock = SimClock()
    dev = make_sim_devices(cfg, model_from_config(cfg), clock.now)
    assert isinstance(dev.camera, Camera)
    assert isinstance(dev.actuator, TendonActuator)
    frame = dev.camera.read(0.1)
    assert frame.color_bgr.shape == (720, 1280, 3) and frame.color_bgr.dtype == np.uint8
    assert frame.depth_raw.shape == (720, 1280) and frame.depth_raw.dtype == np.uint16
    assert frame.timestamp_s == 0.0


def test_actuator_lag_speed_limit_and_stops():
    p = SimRobotParams(sections=1, actuator_time_constant_s=0.3, max_tendon_speed_mps=0.02)
    world = PccPlant(p)
    world.set_setpoint(np.array([[0.081, 0.081, 0.081]]))
    world.advance_to(0.3)
    # First-order lag: 1 - e^-1 of the way after one time constant.
    np.testing.assert_allclose(world.lengths_m - 0.08, 0.001 * (1 - np.exp(-1)), rtol=1e-3)
    world.set_setpoint(np.array([[0.3, 0.3, 0.3]]))
    before = world.lengths_m.copy()
    world.advance_to(1.3)
    assert np.all(world.lengths_m - before <= 0.02 * 1.0 + 1e-12)
    world.advance_to(20.0)
    np.testing.assert_allclose(world.lengths_m, 0.2)   # the stop, not the setpoint


def test_the_true_bend_follows_a_radius_error_changed_while_it_runs():
    """The simulation panel replaces the plant's params mid-run (app.ui.simulation_controls):
    the true tendon map must follow, whatever the plant keeps of it."""
    world = PccPlant(SimRobotParams(sections=1, tendon_radius_error=0.0,
                                    actuator_time_constant_s=0.0), np.array([[0.1, 0.12, 0.14]]))
    bent = world.true_bend()[0, 1:]
    world.params = dataclasses.replace(world.params, tendon_radius_error=0.25)
    np.testing.assert_allclose(world.true_bend()[0, 1:], bent / 1.25)   # w = (const) / d


def test_actuator_refuses_nan_and_clips_and_holds():
    cfg = load_config(None)
    clock = SimClock()
    dev = make_sim_devices(cfg, model_from_config(cfg), clock.now)
    bad = np.full((2, 3), 0.1)
    bad[0, 1] = np.nan
    report = dev.actuator.command(bad)
    assert report.rejected and np.all(np.isfinite(dev.actuator.accepted()))
    report = dev.actuator.command(np.full((2, 3), 0.5))
    assert report.clipped and np.all(report.accepted_m == 0.2)
    clock.sleep_until(1.0)
    dev.actuator.hold()
    np.testing.assert_allclose(dev.actuator.accepted(), dev.plant.lengths_m)
    assert np.all(dev.plant.lengths_m < 0.2)


def test_true_radius_differs_from_model():
    cfg = load_config(None)
    dev = make_sim_devices(cfg, model_from_config(cfg), SimClock().now)
    assert abs(dev.plant.params.true_tendon_radius_m - 0.022) < 1e-12


def test_rendered_markers_are_detected_with_subpixel_accuracy():
    cfg = load_config(None)
    model = model_from_config(cfg)
    lengths = np.array([[0.12, 0.15, 0.14], [0.15, 0.12, 0.13]])
    dev = make_sim_devices(cfg, model, SimClock().now, lengths)
    truth = model.features_of_lengths(lengths)   # the sim's radius differs: compare with truth
    from core.camera_model import features_from_points, transform_points
    from core.pcc import feature_points
    pts = transform_points(model.cam_T_base,
                           feature_points(dev.plant.true_bend(), model.marker_offset_m))
    truth = features_from_points(pts, model.intrinsics)
    errs = []
    for _ in range(5):
        f = dev.camera.read(0.1)
        obs = observe(f.color_bgr, f.depth_raw, f.depth_scale_m, 2, make_detector(),
                      model.intrinsics)
        assert obs.visible.all()
        errs.append(obs.features - truth)
    errs = np.array(errs)
    assert np.abs(errs[..., :2]).max() < 1.0                  # px
    depth_err_mm = np.abs(np.exp(errs[..., 2]) - 1) * np.exp(truth[:, 2]) * 1e3
    assert depth_err_mm.max() < 5.0
    assert depth_err_mm.std() > 0.0                           # the noise is really there


def test_depth_has_holes_and_noise_grows_with_distance():
    cfg = load_config(None)
    model = model_from_config(cfg)
    dev = make_sim_devices(cfg, model, SimClock().now)
    frames = [dev.camera.read(0.1).depth_raw.astype(float) for _ in range(4)]
    holes = np.mean([np.mean(f == 0) for f in frames])
    assert 0.005 < holes < 0.1
    stack = np.array(frames)
    valid = np.all(stack > 0, axis=0)
    std = np.where(valid, stack.std(axis=0), np.nan)
    near = np.nanmean(std[700:, 600:700])     # the table near the camera
    far = np.nanmean(std[200:300, 100:300])   # the wall at 1.6 m
    assert far > near


def test_noise_can_be_changed_while_running():
    cfg = load_config(None)
    dev = make_sim_devices(cfg, model_from_config(cfg), SimClock().now)
    noisy = dev.camera.read(0.1).color_bgr.astype(float)
    dev.renderer.set_noise(image_noise_std=0.0)
    a = dev.camera.read(0.1).color_bgr.astype(float)
    b = dev.camera.read(0.1).color_bgr.astype(float)
    assert np.abs(a - b).max() == 0 and np.abs(noisy - a).std() > 1.0
    dev.renderer.set_noise(depth_subpixel_std=0.3)
    assert dev.renderer.params.depth_subpixel_std == 0.3
