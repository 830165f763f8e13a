"""Fixtures and helpers of the Dynamixel tests: six tendon servos and a gripper (id 7) on the
emulated bus, every horn at tick 2048 (the calibration's zero, tendons at 80 mm)."""

import contextlib
import threading
import time

import numpy as np
import pytest

from drivers.dynamixel.actuator import DynamixelTendonActuator, DynamixelTendonSettings
from drivers.dynamixel.bus import DynamixelBus
from drivers.dynamixel.emulator import DynamixelEmulator
from drivers.dynamixel.spool import SpoolCalibration

IDS = [[1, 2, 3], [4, 5, 6]]


FLAT = [i for row in IDS for i in row]


ZERO = 2048


CAL = SpoolCalibration(0.08, np.full((2, 3), ZERO), 0.01, np.array([[1, 1, 1], [1, -1, 1]]))


def settings(**kw):
    base = dict(ids=np.array(IDS), calibration=CAL, length_min_m=0.08, length_max_m=0.20,
                max_speed_mps=0.02, watchdog_s=0.5, error_poll_s=0.05)
    base.update(kw)
    return DynamixelTendonSettings(**base)


@pytest.fixture
def emulator():
    with DynamixelEmulator(FLAT + [7], positions={i: ZERO for i in FLAT + [7]}) as emu:
        yield emu


@pytest.fixture
def actuator(emulator):
    act = DynamixelTendonActuator(DynamixelBus(emulator.port, 1_000_000), settings())
    act.connect()
    yield act
    act.close()


@contextlib.contextmanager
def transfer_stuck(actuator, for_s: float = 5.0):
    """A transfer that owns the actuator's bus (its lock) and does not return, for for_s or
    until the block ends (then it returns and is waited for)."""
    release = threading.Event()

    def stuck():
        with actuator._lock:
            release.wait(for_s)

    holder = threading.Thread(target=stuck, daemon=True)
    holder.start()
    time.sleep(0.05)                    # it owns the bus by now
    try:
        yield
    finally:
        release.set()
        holder.join(2)
