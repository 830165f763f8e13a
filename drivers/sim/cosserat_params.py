"""The Cosserat plant's physics, as `[sim.cosserat]` gives it. Apart from
drivers.sim.cosserat_plant so that reading a configuration does not import PyElastica."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class CosseratParams:
    """The rod's physics. The defaults are an origami module of the paper's size: 20 g, 5 N of
    tendon tension to halve its length, 2 N more on one tendon to bend it 90 deg at 0.1 m.

    The stiffnesses are those of a section of the paper's 25 mm body radius; a section of
    another body radius r has its stretch and shear stiffness times r / 25 mm and its bending
    and torsion stiffness times (r / 25 mm)^3 (a thin-walled module), its mass the same.
    Tendons are routed as the robot's tendon map says (drivers.sim.cosserat_plant), at the
    true tendon radii. 20 elements per section put the tips within 1 mm of a continuous rod's;
    the step's cost is mostly PyElastica's Python, so more elements cost little."""

    elements_per_section: int = 20
    time_step_s: float = 1e-4
    axial_stiffness_n: float = 10.0          # EA
    bending_stiffness_nm2: float = 0.005     # EI
    shear_stiffness_n: float = 50.0          # kappa G A
    torsional_stiffness_nm2: float = 0.004   # G J
    mass_per_section_kg: float = 0.02
    gravity_mps2: float = 9.81
    damping_per_s: float = 4.0               # velocity decay rate of the whole rod
    servo_stiffness_n_per_m: float = 5000.0  # k: tension per m of path beyond the motor's length
    servo_damping_ns_per_m: float = 0.5      # c
    settle_s: float = 1.0                    # simulated time the start shape is let settle

    def servo_step_numbers(self) -> tuple[float, float]:
        """(sqrt(k / m) dt, c dt / m) for the lightest node (m: half an element's mass): the
        explicit step resolves the tendon servo when these stay small. Measured at dt 1e-4 s,
        20 elements: c dt / m = 0.4 makes the tensions chatter (std 1 N on 1 N), 0.1 does not."""
        m = self.mass_per_section_kg / self.elements_per_section / 2
        dt = self.time_step_s
        return (self.servo_stiffness_n_per_m / m) ** 0.5 * dt, self.servo_damping_ns_per_m * dt / m
