"""Helpers shared by the control tests: a loop on the simulated devices and clock, stepped by
hand; the control thread on the wall clock; wrappers that count and hang devices."""

import threading
import time

import numpy as np

from app.config import load_config
from app.config.robot_model import model_from_config
from app.control.clock import SimClock, WallClock
from app.control.loop import ControlLoop, LoopSettings
from app.control.thread import ControlThread
from app.devices.sim import make_sim_devices


def make_loop(**settings):
    cfg = load_config(None)
    model = model_from_config(cfg)
    clock = SimClock()
    dev = make_sim_devices(cfg, model, clock.now)
    loop = ControlLoop(model, dev.camera, dev.actuator, clock, LoopSettings(**settings))
    ref = model.features_of_lengths(np.array([[0.12, 0.16, 0.15], [0.16, 0.12, 0.14]]))
    return loop, clock, dev, ref


def run(loop, clock, cycles, start=0):
    recs = []
    for k in range(start, start + cycles):
        clock.sleep_until(k * loop.settings.period_s)
        recs.append(loop.step())
    return recs


def make_thread(rate_hz=20.0):
    cfg = load_config(None)
    model = model_from_config(cfg)
    clock = WallClock()
    dev = make_sim_devices(cfg, model, clock.now)
    loop = ControlLoop(model, dev.camera, dev.actuator, clock, LoopSettings(rate_hz=rate_hz))
    ref = model.features_of_lengths(np.array([[0.12, 0.16, 0.15], [0.16, 0.12, 0.14]]))
    return ControlThread(loop), dev, ref


class HangingCamera:
    """Wraps a camera; read() blocks while `gate` is clear (a driver stuck in I/O)."""

    def __init__(self, camera):
        self.camera = camera
        self.gate = threading.Event()
        self.gate.set()

    def __getattr__(self, name):
        return getattr(self.camera, name)

    def read(self, timeout_s):
        self.gate.wait()
        return self.camera.read(timeout_s)


class CountingActuator:
    """Wraps an actuator; counts commands and holds, and can be made to raise."""

    def __init__(self, actuator):
        self.actuator = actuator
        self.commands = []
        self.holds = []
        self.raise_on_command = False
        self.raise_on_hold = False

    def __getattr__(self, name):
        return getattr(self.actuator, name)

    def command(self, setpoint):
        if self.raise_on_command:
            raise OSError("bus unplugged")
        report = self.actuator.command(setpoint)
        if not report.held:                 # refused by a Stop's latch: nothing was written
            self.commands.append(time.monotonic())
        return report

    def hold(self):
        self.holds.append(time.monotonic())
        if self.raise_on_hold:
            raise OSError("bus unplugged")
        return self.actuator.hold()

    def stop(self, timeout_s=None):
        self.holds.append(time.monotonic())
        if self.raise_on_hold:
            raise OSError("bus unplugged")
        return self.actuator.stop(timeout_s)
