from pathlib import Path

import pytest

from app.config import ConfigError, load_config, loads_config

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock

ROOT = Path(__file__).resolve().parents[3]
REF2 = """
[reference]
arcs = [{length_m = 0.15, curvature_per_m = 5.0, direction_deg = 30.0},
        {length_m = 0.12, curvature_per_m = 2.0, direction_deg = 0.0}]
"""


def test_defaults_match_the_issue():
    cfg = loads_config(REF2, need_reference=True)
    assert cfg.robot.sections == 2 and cfg.robot.tendon_radius_m == 0.02
    cam = cfg.camera
    assert (cam.width, cam.height, cam.fx, cam.cx) == (1280, 720, 910, 640)
    assert cfg.camera.base_position_m == [0.0, -0.25, 0.7]
    assert cfg.sim.tendon_radius_error == 0.10 and cfg.sim.actuator_time_constant_s == 0.3
    assert cfg.controller.gain == 0.5 and cfg.controller.rate_hz == 10
    assert cfg.run.duration_s == 30.0 and cfg.run.start == "retracted"


@pytest.mark.parametrize("text, key", [
    ("[camera]\nfxx = 3\n" + REF2, "camera.fxx"),
    ("[camer]\nfx = 3\n" + REF2, "camer"),
    ("[controller]\nrate_hz = 0\n" + REF2, "controller.rate_hz"),
    ("[controller]\nrate_hz = -10\n" + REF2, "controller.rate_hz"),
    ("[camera]\nfx = 'wide'\n" + REF2, "camera.fx"),
    ("[reference]\narcs = [{length_m = 0.15, curvature_per_m = 5.0, direction_deg = 30.0}]\n",
     "reference.arcs"),
    ("[reference]\narcs = [{length_m = 0.15, curvature_per_m = 5.0, direction_deg = 30.0},"
     "{length_m = 0.25, curvature_per_m = 0.0, direction_deg = 0.0}]\n", "reference.arcs"),
    ("[reference]\ntendon_lengths_m = [[0.1, 0.1, 0.1], [0.1, 0.1, 0.3]]\n",
     "reference.tendon_lengths_m"),
    ("[reference]\narcs = [{length_m = 0.15, curvature_per_m = 5.0}]\n", "direction_deg"),
    ("[run]\nstart = 'sideways'\n" + REF2, "run.start"),
    ("[camera]\ntracking = 'roi'\n" + REF2, "camera.tracking"),
    ("[sim]\nplant = 'fem'\n" + REF2, "sim.plant"),
    ("[controller]\nlaw = 'pid'\n" + REF2, "controller.law"),
    ("[robot]\nextra_markers = [{section = 3, offset_m = [0, 0.03, 0]}]\n" + REF2,
     "robot.extra_markers[0].section"),
    ("[robot]\nextra_markers = [{section = 1, offset_m = [0, 0, 0]}]\n" + REF2,
     "robot.extra_markers[0].offset_m"),
    ("[robot]\nextra_markers = [{section = 1, offset_m = [0, 0.03, 0], id = 4}]\n" + REF2,
     "robot.extra_markers[0].id"),
    ("[controller]\nstall_timeout_s = 0.1\n" + REF2, "controller.stall_timeout_s"),
    ("[robot]\nreach_bend_coupling = 0.4\n" + REF2, "robot.reach_bend_coupling"),
    ("[sim]\nmotor_deadband_m = -0.001\n" + REF2, "sim.motor_deadband_m"),
    ("[sim]\ntendon_backlash_m = 0.5\n" + REF2, "sim.tendon_backlash_m"),
    ("[sim]\ncamera_latency_s = 0.08\ncamera_jitter_s = 0.03\n" + REF2, "sim.camera_latency_s"),
    ("[sim]\ncamera_drop_rate = 0.9\n" + REF2, "sim.camera_drop_rate"),
    ("[sim]\nmarker_occlusion_rate = -0.1\n" + REF2, "sim.marker_occlusion_rate"),
    ("[sim]\ndepth_flying_pixels = 1.5\n" + REF2, "sim.depth_flying_pixels"),
    ("[devices.camera]\nmissed_frames_limit = 0\n" + REF2, "devices.camera.missed_frames_limit"),
    ("[sim.cosserat]\nelements = 10\n" + REF2, "sim.cosserat.elements"),
    ("[sim.cosserat]\ntime_step_s = 2e-4\n" + REF2, "sim.cosserat.time_step_s"),
    ("[sim.cosserat]\naxial_stiffness_n = -1\n" + REF2, "sim.cosserat.axial_stiffness_n"),
    ("[sim.cosserat]\nservo_damping_ns_per_m = 2.0\n" + REF2,
     "sim.cosserat.servo_damping_ns_per_m"),
    ("[sim.cosserat]\nservo_stiffness_n_per_m = 1e5\n" + REF2,
     "sim.cosserat.servo_stiffness_n_per_m"),
    ("[camera]\nfull_frame_every = 0\n" + REF2, "camera.full_frame_every"),
    ("[camera.markerless]\nmin_pointz = 10\n" + REF2, "camera.markerless.min_pointz"),
    ("[camera.markerless]\nmin_points = 0\n" + REF2, "camera.markerless.min_points"),
    ("[camera.markerless]\nmin_points = 900\n" + REF2, "camera.markerless.min_points"),
    ("[camera.markerless]\nmax_median_m = 0.0\n" + REF2, "camera.markerless.max_median_m"),
    ("[camera.markerless]\nmin_coverage = 1.5\n" + REF2, "camera.markerless.min_coverage"),
    ("[camera.markerless]\ngate_m = nan\n" + REF2, "camera.markerless.gate_m"),
    ("[camera.markerless]\ntip_margin_m = -0.001\n" + REF2, "camera.markerless.tip_margin_m"),
    ("[camera]\nfx = 1e-300\n" + REF2, "camera.fx"),
    ("[robot]\nmarker_offset_m = [2.0, 2.0, 2.0]\n" + REF2, "robot.marker_offset_m"),
    ("", "reference"),
])
def test_bad_input_names_the_key(text, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.").replace("[", r"\[")):
        loads_config(text, need_reference=True)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_config(tmp_path / "nope.toml")


@pytest.mark.parametrize("text, key", [
    ('[devices]\ncamera = "sim"\n', "devices.camera"),
    ('[devices.camera]\ntype = "kinect"\n', "devices.camera.type"),
    ('[devices.camera]\ntype = "replay"\n', "devices.camera.path"),
    ('[devices.camera]\ntype = "realsense"\n', "devices.actuator.type"),
    ('[devices.actuator]\ntype = "dynamixel"\n', "devices.actuator.type"),
    ('[devices.camera]\ntype = "realsense"\n[devices.actuator]\ntype = "dynamixel"\n'
     'ids = [[1, 2, 3]]\n', "devices.actuator.ids"),
    ('[devices.camera]\ntype = "realsense"\n[devices.actuator]\ntype = "dynamixel"\n'
     'ids = [[1, 2, 3], [4, 5, 1]]\n', "devices.actuator.ids"),
    ('[devices.camera]\ntype = "realsense"\n[devices.actuator]\ntype = "dynamixel"\n'
     'watchdog_s = 0.1\n', "devices.actuator.watchdog_s"),
    ('[devices.actuator]\nbaudrate = 12345\n', "devices.actuator.baudrate"),
    ('[devices.gripper]\ntype = "dynamixel"\n', "devices.gripper.type"),
    ('[devices.camera]\nmax_frame_age_s = 0\n', "devices.camera.max_frame_age_s"),
    ('[devices.camera]\nflavour = 1\n', "devices.camera.flavour"),
])
def test_bad_device_keys_are_named(text, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        loads_config(text)


def test_device_paths_are_relative_to_the_file(tmp_path):
    (tmp_path / "sub").mkdir()
    path = tmp_path / "sub" / "robot.toml"
    path.write_text('[devices.camera]\ntype = "replay"\npath = "rec.db3"\n'
                    '[devices.actuator]\ntype = "dynamixel"\ncalibration = "../t.toml"\n')
    cfg = load_config(path)
    assert cfg.devices.camera.path == str(tmp_path / "sub" / "rec.db3")
    assert cfg.devices.actuator.calibration == str(tmp_path / "t.toml")


def test_non_utf8_file_is_a_message(tmp_path):
    path = tmp_path / "bin.toml"
    path.write_bytes(b"[robot]\nsections = \xff\xfe\n")
    with pytest.raises(ConfigError, match="not UTF-8"):
        load_config(path)


@pytest.mark.parametrize("text, key", [
    ("[controller]\nmax_tendon_speed_mps = 1e9\n", "controller.max_tendon_speed_mps"),
    ("[controller]\ngain = 1e9\n", "controller.gain"),
    ("[controller]\ngain = 20.0\nrate_hz = 10\n", "controller.gain"),
    ("[controller]\nrate_hz = 0.01\n", "controller.rate_hz"),
    ("[run]\nduration_s = 1e9\n", "run.duration_s"),
    ("[robot]\nlength_max_m = 50.0\n", "robot.length_max_m"),
    ("[robot]\ntendon_radius_m = 3.0\n", "robot.tendon_radius_m"),
    ("[app]\nmarker_loss_timeout_s = 1e6\n", "app.marker_loss_timeout_s"),
    ("[controller]\nsettle_threshold_px = 1e9\n", "controller.settle_threshold_px"),
])
def test_limits_without_bounds_are_refused(text, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        loads_config(text + REF2, need_reference=True)


@pytest.mark.parametrize("name", ["realistic_two_sections.toml", "realistic_three_sections.toml",
                                  "realistic_tapered_three_sections.toml"])
def test_the_realistic_profiles_turn_on_what_a_lab_meets(name):
    cfg = load_config(ROOT / "static" / "scenarios" / name, need_reference=True)
    s = cfg.sim
    assert s.plant == "cosserat" and s.cosserat.gravity_mps2 > 9
    assert min(s.motor_deadband_m, s.tendon_backlash_m, s.camera_latency_s, s.camera_jitter_s,
               s.camera_drop_rate, s.marker_occlusion_rate) > 0
    assert any(s.camera_position_error_m) and any(s.camera_rotation_error_deg)


def test_the_cosserat_table_is_read():
    cfg = loads_config("[sim]\nplant = 'cosserat'\n[sim.cosserat]\nelements_per_section = 12\n"
                       "gravity_mps2 = 0\n" + REF2)
    assert cfg.sim.plant == "cosserat"
    assert cfg.sim.cosserat.elements_per_section == 12 and cfg.sim.cosserat.gravity_mps2 == 0.0
    assert loads_config(REF2).sim.plant == "pcc"


def test_tracking_settings_reach_the_loop():
    from app.control.loop import LoopSettings
    from core.markerless_fit import MarkerlessSettings
    from core.markerless_tracker import TrustSettings

    assert LoopSettings.from_config(loads_config(REF2)).track_in_windows
    cfg = loads_config("[camera]\ntracking = 'full_frame'\nfull_frame_every = 7\n" + REF2)
    settings = LoopSettings.from_config(cfg)
    assert not settings.track_in_windows and settings.full_frame_every == 7
    assert not settings.markerless
    cfg = loads_config("[camera]\ntracking = 'markerless'\n[sim]\ndraw_markers = false\n"
                       "body_occlusion_rate = 0.5\n" + REF2)
    assert LoopSettings.from_config(cfg).markerless and cfg.sim.body_occlusion_rate == 0.5
    with pytest.raises(ConfigError, match="camera.tracking.*markerless"):
        loads_config("[camera]\ntracking = 'depth'\n" + REF2)
    with pytest.raises(ConfigError, match="sim.body_occlusion_rate"):
        loads_config("[sim]\nbody_occlusion_rate = 2.0\n" + REF2)
    cfg = loads_config("[camera]\ntracking = 'markerless'\n[camera.markerless]\nmin_points = 25\n"
                       "max_median_m = 0.005\ngate_m = 0.02\ntip_margin_m = 0.01\n" + REF2)
    settings = LoopSettings.from_config(cfg)
    assert (settings.markerless_trust.min_points, settings.markerless_trust.max_median_m) == \
        (25, 0.005)
    assert (settings.markerless_fit.gate_m, settings.markerless_fit.tip_margin_m) == (0.02, 0.01)
    default = LoopSettings.from_config(loads_config(REF2))
    assert default.markerless_trust == TrustSettings() and \
        default.markerless_fit == MarkerlessSettings()
