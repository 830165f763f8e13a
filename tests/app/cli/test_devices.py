"""`python -m app devices` against the emulated bus (in-process, through the real SDK)."""

import json

from app.cli.main import main
from drivers.dynamixel.emulator import ADDR_TORQUE, DynamixelEmulator

FLAT = [1, 2, 3, 4, 5, 6]


def config(tmp_path, port, gripper=True):
    text = f"""
[devices.camera]
type = "realsense"
serial = "123456"
[devices.actuator]
type = "dynamixel"
port = "{port}"
baudrate = 1000000
ids = [[1, 2, 3], [4, 5, 6]]
"""
    if gripper:
        text += '[devices.gripper]\ntype = "dynamixel"\nid = 7\n'
    path = tmp_path / "robot.toml"
    path.write_text(text)
    return path


def test_every_servo_listed_and_a_missing_camera_named(tmp_path, capsys):
    with DynamixelEmulator(FLAT + [7], positions=dict.fromkeys(FLAT + [7], 2048)) as emu:
        status = main(["devices", "--config", str(config(tmp_path, emu.port)), "--json"])
    report = json.loads(capsys.readouterr().out)
    assert status == 1                          # no RealSense 123456 on this machine
    assert report["problems"] == ["camera: RealSense 123456 not found"]
    assert [r["id"] for r in report["servos"]] == FLAT + [7]
    row = report["servos"][0]
    assert row["model_number"] == 1020 and row["firmware"] == 52
    assert 0 < row["round_trip_ms"] < 1000                 # each servo's ping, timed
    # A pty's latency timer cannot be read: taken as the FTDI's 16 ms, and how to set it said.
    assert "latency timer is taken to be" in report["latency_timer"]
    assert row["present_position"] == 2048 and row["hardware_error"] is None
    assert report["servos"][-1]["role"] == "gripper"


def test_missing_servo_and_hardware_error_are_named(tmp_path, capsys):
    with DynamixelEmulator([1, 2, 3, 4, 6], positions=dict.fromkeys(FLAT, 2048)) as emu:
        emu.servo(2).inject_hardware_error(0x01)
        status = main(["devices", "--config", str(config(tmp_path, emu.port, False)), "--json"])
    report = json.loads(capsys.readouterr().out)
    assert status == 1
    assert any("servo 2 (section 1, tendon 2) hardware error: input voltage" in p
               for p in report["problems"]) or report["servos"][1]["hardware_error"]
    assert not report["servos"][4]["answers"] and report["servos"][4]["id"] == 5


def test_release_turns_the_torque_off(tmp_path, capsys):
    with DynamixelEmulator(FLAT, positions=dict.fromkeys(FLAT, 2048)) as emu:
        for i in FLAT:
            emu.servo(i).table[ADDR_TORQUE] = 1
        main(["devices", "--config", str(config(tmp_path, emu.port, False)), "--release"])
        assert all(emu.servo(i).table[ADDR_TORQUE] == 0 for i in FLAT)
    assert "torque off" in capsys.readouterr().out


def test_simulated_devices_answer(capsys):
    assert main(["devices"]) == 0
    assert "configured camera: sim: answers" in capsys.readouterr().out


def test_invalid_config_exits_2(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text('[devices.actuator]\ntype = "stepper"\n')
    assert main(["devices", "--config", str(path)]) == 2
    assert "devices.actuator.type" in capsys.readouterr().err


def test_after_a_power_cut_devices_shows_every_tendon_length_from_the_saved_turns(tmp_path,
                                                                                 capsys):
    import numpy as np

    from drivers.dynamixel.turns import save_turns

    zero = 2 * 4096 + 300                          # the spools' zero: two turns up
    (tmp_path / "tendons.toml").write_text(
        f"length_at_zero_m = 0.08\nzero_ticks = [[{zero}, {zero}, {zero}], "
        f"[{zero}, {zero}, {zero}]]\n")
    at_100_mm = int(round(zero - 0.02 / 0.01 * 4096 / (2 * np.pi)))
    save_turns(tmp_path / "tendons.turns.json", dict.fromkeys(FLAT, at_100_mm))
    with DynamixelEmulator(FLAT, positions=dict.fromkeys(FLAT, at_100_mm),
                           operating_mode=4) as emu:
        emu.power_cycle()                          # every servo now reads within one turn
        main(["devices", "--config", str(config(tmp_path, emu.port, gripper=False)),
              "--json"])
        report = json.loads(capsys.readouterr().out)
        assert all(abs(r["length_mm"] - 100.0) < 1.0 for r in report["servos"])
        assert all(r["turn"].startswith("resolved (+") for r in report["servos"])
        emu.servo(2)._fpos += 2048                 # turned by hand, unpowered
        emu.power_cycle([2])
        status = main(["devices", "--config", str(config(tmp_path, emu.port, gripper=False)),
                       "--json"])
    report = json.loads(capsys.readouterr().out)
    assert status == 1 and any("servo 2" in p and "turn" in p for p in report["problems"])
