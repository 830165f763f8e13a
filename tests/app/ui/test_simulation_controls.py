"""The simulation panel's controls: a noise slider makes its new noise on the UI's thread, and
the control thread only swaps it in between two cycles (making it takes ~0.2 s: on the control
thread it delayed cycles past the thread's watchdog)."""

import threading
import time

import numpy as np
import pytest

from app.config import load_config
from app.config.robot_model import model_from_config
from app.control.clock import SimClock
from app.devices.sim import make_sim_devices
from app.ui.simulation_controls import SimulationControls

pytestmark = pytest.mark.sim_clock


class QueueOnly:
    """What SimulationControls asks of the control thread: calls to run between two cycles."""

    def __init__(self):
        self.calls = []

    def call_in_loop(self, fn):
        self.calls.append(fn)

    def submit(self, command, payload=None):
        pass


def test_a_noise_change_is_made_on_the_callers_thread_and_only_swapped_in_by_the_loop():
    cfg = load_config(None)
    sim = make_sim_devices(cfg, model_from_config(cfg), SimClock().now)
    loop = QueueOnly()
    controls = SimulationControls(sim, loop)
    made_on = []
    prepare = sim.renderer.prepare_noise
    sim.renderer.prepare_noise = lambda **kw: (made_on.append(threading.current_thread()),
                                               prepare(**kw))[1]
    controls.set_noise(image_noise_std=0.0)
    assert made_on == [threading.current_thread()]
    assert sim.renderer.params.image_noise_std == cfg.sim.image_noise_std   # not yet
    tic = time.perf_counter()
    loop.calls.pop(0)()                    # what the control thread runs between two cycles
    swap_ms = (time.perf_counter() - tic) * 1e3
    print(f"noise swapped in on the control thread in {swap_ms:.3f} ms")
    a = sim.camera.read(0.1).color_bgr.astype(float)
    b = sim.camera.read(0.1).color_bgr.astype(float)
    assert np.abs(a - b).max() == 0          # no colour noise left
    # Two sliders moved before the loop took either: the last setting holds both values.
    controls.set_noise(depth_subpixel_std=0.3)
    controls.set_noise(image_noise_std=4.0)
    for call in loop.calls:
        call()
    p = sim.renderer.params
    assert (p.image_noise_std, p.depth_subpixel_std) == (4.0, 0.3)
    c = sim.camera.read(0.1).color_bgr.astype(float)
    assert 2.0 < np.abs(c - a).std() < 8.0
