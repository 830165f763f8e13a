import pytest

from app.config import ConfigError, load_config, loads_config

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
    ("", "reference"),
])
def test_bad_input_names_the_key(text, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.").replace("[", r"\[")):
        loads_config(text, need_reference=True)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_config(tmp_path / "nope.toml")
