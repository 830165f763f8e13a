"""The simulation panel (simulated devices only): reset the robot, and change the simulated
robot's mismatch and lag and the camera's noise while it runs. Reset is disabled while the
robot servoes."""

from __future__ import annotations

from app.control.loop import Mode
from app.ui.operator_guard import operator_only


class SimulationPanel:
    def __init__(self, gui, runtime):
        self.runtime = runtime
        s = runtime.cfg.sim
        with gui.add_folder("Simulation", expand_by_default=False):
            self.reset_button = gui.add_button("Reset to retracted")
            self.mismatch = gui.add_slider("Tendon radius error", -0.3, 0.3, 0.01,
                                           s.tendon_radius_error)
            self.lag = gui.add_slider("Actuator lag tau (s)", 0.0, 1.0, 0.05,
                                      s.actuator_time_constant_s)
            self.image_noise = gui.add_slider("Image noise (grey levels)", 0.0, 10.0, 0.5,
                                              s.image_noise_std)
            self.depth_noise = gui.add_slider("Depth noise (disparity px)", 0.0, 0.5, 0.01,
                                              s.depth_subpixel_std)
        self.reset_button.on_click(operator_only(runtime, lambda _e: runtime.reset_simulation()))
        self.image_noise.on_update(operator_only(runtime, lambda _e: runtime.set_noise(
            image_noise_std=float(self.image_noise.value))))
        self.depth_noise.on_update(operator_only(runtime, lambda _e: runtime.set_noise(
            depth_subpixel_std=float(self.depth_noise.value))))
        self.mismatch.on_update(operator_only(runtime, lambda _e: runtime.set_simulation(
            tendon_radius_error=float(self.mismatch.value))))
        self.lag.on_update(operator_only(runtime, lambda _e: runtime.set_simulation(
            actuator_time_constant_s=float(self.lag.value))))

    def refresh(self, mode: Mode) -> None:
        disabled = mode is Mode.RUNNING
        if self.reset_button.disabled != disabled:
            self.reset_button.disabled = disabled
