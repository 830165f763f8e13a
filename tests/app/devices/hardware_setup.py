"""What the hardware-driver tests share: a recording of the simulated robot seen by a 640x360
camera (made by the SDK's recorder; conftest.py's hardware_recording fixture), and a config
naming the replay camera and the Dynamixel bus emulated on a pty."""

import numpy as np

from app.config import loads_config
from tests.drivers.realsense_recording import SMALL_CAMERA_TOML, record_simulated_robot

IDS = [[1, 2, 3], [4, 5, 6]]
FLAT = [i for row in IDS for i in row]
ZERO = 2048
SPOOL_M = 0.01
TICKS_PER_M = 4096 / (2 * np.pi) / SPOOL_M
CAMERA = SMALL_CAMERA_TOML


def make_hardware_recording(path):
    """4 s of the simulated robot moving, at 15 fps (4 s to write: the recorder is real-time)."""
    record_simulated_robot(path, loads_config(CAMERA), seconds=4.0, fps=15,
                           target_lengths_m=[[0.10, 0.09, 0.095], [0.09, 0.10, 0.095]])
    return path


def hardware_config(tmp_path, recording, port, extra: str = "", repeat: bool = False):
    """A config file for the replay camera and the emulated bus, its tendon calibration beside
    it (every servo at ZERO is a tendon at the shortest length)."""
    (tmp_path / "tendons.toml").write_text(
        f"length_at_zero_m = 0.08\nzero_ticks = [[{ZERO}, {ZERO}, {ZERO}], "
        f"[{ZERO}, {ZERO}, {ZERO}]]\n")
    text = CAMERA + f"""
[controller]
rate_hz = 10
max_tendon_speed_mps = 0.02
[devices.camera]
type = "replay"
path = "{recording}"
repeat = {str(repeat).lower()}
[devices.actuator]
type = "dynamixel"
port = "{port}"
baudrate = 1000000
ids = {IDS}
spool_radius_m = {SPOOL_M}
calibration = "tendons.toml"
""" + extra
    path = tmp_path / "hw.toml"
    path.write_text(text)
    return path
