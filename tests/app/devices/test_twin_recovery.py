"""Recovery from a latched hardware error on the twin (the real driver on the emulated bench,
through the control loop as the app runs it): an overload mid-run faults naming the servo and
the error; Recover reboots it and restores its turn; the next Start converges."""

import numpy as np

from app.config.robot_model import model_from_config
from app.control.clock import WallClock
from app.control.loop import ControlLoop, LoopSettings, Mode
from app.control.scheduling import Scheduling, control_thread
from app.devices.factory import open_devices
from core.stall_watch import section_errors
from tests.app.devices.twin_setup import twin_config


def test_an_overload_mid_run_faults_by_name_and_recover_brings_the_robot_back(tmp_path):
    cfg = twin_config(tmp_path)
    clock = WallClock()
    devices, model = open_devices(cfg, model_from_config(cfg), clock.now, read_deadline=True)
    with devices:
        bench = devices.twin.bench
        loop = ControlLoop(model, devices.camera, devices.actuator, clock,
                           LoopSettings.from_config(cfg))
        thread = control_thread(loop, Scheduling.from_config(cfg), devices.world_step)
        first = np.array([[0.14, 0.10, 0.12], [0.10, 0.14, 0.12]])
        loop.submit("set_reference", model.features_of_lengths(first))
        loop.submit("start")
        thread.run(cycles=20)                           # 2 s: on its way
        assert loop.mode is Mode.RUNNING, loop.message
        bench.emulator.servo(4).inject_hardware_error(0x20)      # overload: torque off
        thread.run(until=lambda rec: rec.mode is Mode.FAULT)
        print(f"fault: {loop.message}")
        assert "servo 4 (section 2, tendon 1): hardware error: overload" in loop.message
        assert "commanded" in loop.message and "devices reboot 4" in loop.message

        loop.submit("recover")
        thread.run(cycles=2)
        print(f"recover: {loop.message}")
        assert loop.mode is Mode.HOLDING and loop.message.startswith("Recovered: servo 4")
        assert bench.emulator.servo(4).table[70] == 0            # the error cleared
        np.testing.assert_allclose(devices.actuator.measured(), bench.lengths_m(), atol=1e-3)

        second = np.array([[0.12, 0.12, 0.10], [0.12, 0.10, 0.14]])
        reference = model.features_of_lengths(second)
        loop.submit("set_reference", reference)
        loop.submit("start")

        def settled(rec) -> bool:
            return bool(np.max(section_errors(rec.features, reference)[0]) < 3.0)

        thread.run(cycles=200, until=lambda rec: rec.mode is not Mode.RUNNING or settled(rec))
        rec = thread.latest().record
        assert rec.mode is Mode.RUNNING and settled(rec), rec.message   # converged in the image
        np.testing.assert_allclose(devices.actuator.measured(), bench.lengths_m(), atol=1e-3)
    assert bench.emulator.violations == {}


def test_the_twins_servos_run_in_a_process_of_their_own_unless_asked_in_process(tmp_path):
    """As hardware is: the program's load and freezes are not the bench's (a SIGSTOP of the
    program leaves the servos' watchdogs counting, tests/app/devices/test_twin.py)."""
    import os

    from drivers.dynamixel.emulator import DynamixelEmulator
    from drivers.dynamixel.emulator.process import EmulatorProcess

    for in_process, kind in ((False, EmulatorProcess), (True, DynamixelEmulator)):
        cfg = twin_config(tmp_path, in_process=in_process)
        devices, _ = open_devices(cfg, model_from_config(cfg), WallClock().now)
        with devices:
            emulator = devices.twin.bench.emulator
            assert isinstance(emulator, kind)
            if not in_process:
                assert emulator._child.pid != os.getpid() and emulator._child.poll() is None
            np.testing.assert_allclose(devices.actuator.measured(),
                                       devices.twin.bench.lengths_m(), atol=1e-3)
        if not in_process:
            assert emulator._child.poll() is not None          # ended with the devices
