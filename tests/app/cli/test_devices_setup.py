"""`python -m app devices setup` against the emulated bus (in-process, through the real SDK): a
factory-default servo (id 1, 57600 baud, position mode) is found and set up beside servos
already set up; an id already in use is refused, naming it."""

import pytest

from app.cli.main import main
from drivers.dynamixel.emulator import ADDR_MODE, DynamixelEmulator
from drivers.interfaces import DeviceError

SET_UP = [2, 3]                 # servos already on the bus at 1 Mbps


def emulator_with_a_new_servo():
    """Servos 2 and 3 at 1 Mbps (set up), a new one at id 1, 57600 baud (the factory's)."""
    return DynamixelEmulator([1, *SET_UP], positions=dict.fromkeys([1, *SET_UP], 2048),
                             baudrates={1: 57600, 2: 1_000_000, 3: 1_000_000})


def test_a_factory_servo_is_set_up_to_its_id_1_mbps_and_extended_position(capsys):
    with emulator_with_a_new_servo() as emu:
        # --dry-run first: it says what it would write, and writes nothing.
        assert main(["devices", "setup", "--port", emu.port, "--id", "4", "--dry-run"]) == 0
        out = capsys.readouterr().out
        assert "would set up id 1 at 57600 baud" in out and "operating mode     4" in out
        assert emu.servo(1).table[ADDR_MODE] == 3 and emu.servo(1).listens_at == 57600

        code = main(["devices", "setup", "--port", emu.port, "--id", "4", "--direction", "-1"])
        out = capsys.readouterr().out
        print(out)
        assert code == 0, out
        assert "found id 1 at 57600 baud (XM430-W350)" in out
        assert "setting up id 1 at 57600 baud" in out
        servo = emu.servo(4)                        # its new id
        assert servo.listens_at == 1_000_000 and servo.table[ADDR_MODE] == 4
        assert servo.table[10] == 1 and servo.table[9] == 0          # reversed, no delay
        assert servo.table[63] == 0x34
        assert 1 not in emu.servos                  # nothing answers at the factory id now
        for i in SET_UP:                            # the others untouched
            assert emu.servo(i).table[ADDR_MODE] == 3 and emu.servo(i).listens_at == 1_000_000
        assert "baud rate          3 (read back)" in out
        assert "id                 4 (read back)" in out


def test_an_id_already_on_the_bus_is_refused_by_name(capsys):
    with emulator_with_a_new_servo() as emu:
        assert main(["devices", "setup", "--port", emu.port, "--id", "3"]) == 1
        err = capsys.readouterr().err
        assert "id 3 is already on the bus (id 3 at 1000000 baud" in err
        assert emu.servo(1).table[ADDR_MODE] == 3            # nothing written


def test_the_new_servo_is_the_one_at_another_rate_else_id_1_and_never_a_guess():
    from drivers.dynamixel.servo_provisioning import Found, choose_new

    set_up = [Found(2, 1_000_000, 1020), Found(3, 1_000_000, 1020)]
    factory = Found(1, 57600, 1020)
    assert choose_new([factory, *set_up], 4, 1_000_000) == factory
    at_the_rate = Found(1, 1_000_000, 1020)                  # a new one already at 1 Mbps
    assert choose_new([at_the_rate, *set_up], 4, 1_000_000) == at_the_rate
    with pytest.raises(DeviceError, match="cannot tell which servo is the new one .*id 1 at "
                                          "57600 baud.*id 5 at 115200 baud"):
        choose_new([factory, Found(5, 115200, 1020)], 4, 1_000_000)
    with pytest.raises(DeviceError, match="cannot tell"):
        choose_new(set_up, 4, 1_000_000)                     # no new one: all set up
    with pytest.raises(DeviceError, match="no servo answers"):
        choose_new([], 4, 1_000_000)
