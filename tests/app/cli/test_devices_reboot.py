"""`python -m app devices reboot` against the emulated bus (in-process, through the real SDK): a
servo whose overload latched comes back with its turn restored from the saved positions."""

import numpy as np

from app.cli.main import main
from app.config import load_config
from app.devices.factory import build_actuator, build_bus
from drivers.dynamixel.emulator import DynamixelEmulator
from tests.app.cli.test_devices import config as devices_config

IDS = [[1, 2, 3], [4, 5, 6]]
FLAT = [1, 2, 3, 4, 5, 6]
ZERO = 2048
TICKS_PER_M = 4096 / (2 * np.pi * 0.01)


def config(tmp_path, port):
    """`devices`' test robot, with its tendon calibration beside it (every servo at ZERO is a
    tendon at the shortest length)."""
    (tmp_path / "tendons.toml").write_text(
        f"length_at_zero_m = 0.08\nzero_ticks = {[[ZERO] * 3] * 2}\n")
    path = devices_config(tmp_path, port, gripper=False)     # ends in [devices.actuator]
    path.write_text(path.read_text() + 'spool_radius_m = 0.01\ncalibration = "tendons.toml"\n')
    return path


def true_lengths(emu):
    return np.array([[0.08 - (emu.horn(i) - ZERO) / TICKS_PER_M for i in row] for row in IDS])


def test_reboot_brings_an_overloaded_servo_back_with_its_turn(tmp_path, capsys):
    # Tendons at 0.12 m: horns at 2048 - 2608 < 0, a turn below the servos' single-turn range.
    start = int(round(ZERO - 0.04 * TICKS_PER_M))
    with DynamixelEmulator(FLAT, positions=dict.fromkeys(FLAT, start), operating_mode=4,
                           horn_limits=dict.fromkeys(FLAT, (start - 9000, ZERO + 200))) as emu:
        path = config(tmp_path, emu.port)
        cfg = load_config(path)
        act = build_actuator(cfg, build_bus(cfg))
        act.connect()                                   # the turns saved beside the tendons
        act.close()
        emu.servo(4).inject_hardware_error(0x20)        # overload: torque off, latched
        assert main(["devices", "reboot", "4", "--config", str(path)]) == 0
        out = capsys.readouterr().out
        assert "servo 4: rebooted (it had: overload)" in out, out
        assert "servo 4: holding, turn resolved (-1 turns lost to power)" in out, out
        assert emu.servo(4).table[70] == 0 and emu.servo(4).table[64] == 1  # cleared, holding
        act = build_actuator(cfg, build_bus(cfg))
        act.connect()
        np.testing.assert_allclose(act.measured(), true_lengths(emu), atol=1e-3)
        np.testing.assert_allclose(act.measured(), 0.12, atol=1e-3)
        act.close()
        assert emu.violations == {}


def test_reboot_refuses_a_servo_not_in_the_configuration(tmp_path, capsys):
    with DynamixelEmulator(FLAT, positions=dict.fromkeys(FLAT, ZERO)) as emu:
        code = main(["devices", "reboot", "9", "--config", str(config(tmp_path, emu.port))])
    assert code == 2
    assert "servo 9: not in the configuration" in capsys.readouterr().err
