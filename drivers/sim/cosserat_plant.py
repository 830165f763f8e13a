"""A plant the controller was not built on: the robot as a soft, extensible Cosserat rod
(PyElastica 1.0), hanging from its base, each section bent and compressed by three tendons that
length-controlled motors pull.

- One rod, `elements_per_section` elements per section, its rest length the sections' longest
  (an origami module springs open when its tendons go slack).
- Three tendons per section, anchored at the section's base and ending at its tip, through an
  eyelet on every element (drivers.sim.tendon_loads), at the true tendon radius (the model's radius
  x (1 + [sim] tendon_radius_error)).
- Each motor is a length servo on its tendon: T = max(0, k (l_path - l_motor) + c dl_path/dt).
  Tendons cannot push. The motor itself follows its setpoint as the PCC plant's motors do
  (drivers.sim.motors): lag, speed limit, length stops.
- Gravity along the base's +z (the robot hangs down), linear damping of every velocity.
- PyElastica stiffens a compressed rod to conserve its volume (bending by 1/e^3, stretching by
  1/e); an origami module does not, so the rod's stiffness matrices are rescaled by the
  dilatation at every step (_Loads).

Implements the plant interface (drivers.sim.plant.SimPlant): advance_to, set_setpoint, reset,
motor_m, lengths_m, backbone, true_tip_poses. PyElastica is imported only here, and this module
only when `[sim] plant = "cosserat"`.
"""

from __future__ import annotations

import threading

import elastica as ea
import numba
import numpy as np

from core.backbone import Backbone
from core.pcc import frames_along_backbone
from core.tendons import TENDON_ANGLES_RAD, bend_from_lengths
from drivers.sim.cosserat_params import CosseratParams
from drivers.sim.motors import motor_step, play
from drivers.sim.pcc_plant import SimRobotParams
from drivers.sim.tendon_loads import apply_tendon_loads, path_lengths


@numba.njit(cache=True)
def _rescale(shear0, bend0, dilatation, voronoi_dilatation, shear, bend):
    for k in range(shear.shape[2]):
        for i in range(3):
            for j in range(3):
                shear[i, j, k] = shear0[i, j, k] * dilatation[k]
    for k in range(bend.shape[2]):
        e3 = voronoi_dilatation[k] ** 3
        for i in range(3):
            for j in range(3):
                bend[i, j, k] = bend0[i, j, k] * e3


class _Loads(ea.NoForces):
    """The tendon servos as a PyElastica forcing, reading the world's motor lengths every step;
    and the origami's stiffness: the stiffness matrices rescaled by the dilatations of this
    step, for the next one (PyElastica steps a memory block, not the rod class, so this cannot
    go into an overridden internal-force method; a change of the dilatations within one 1e-4 s
    step is far below the stiffnesses' uncertainty)."""

    def __init__(self, world: CosseratPlant):
        super().__init__()
        self.world = world

    def apply_forces(self, system, time=0.0) -> None:
        w = self.world
        _rescale(w.shear0, w.bend0, system.dilatation, system.voronoi_dilatation,
                 system.shear_matrix, system.bend_matrix)
        path_lengths(system.position_collection, system.director_collection, w.start_nodes,
                     w.end_nodes, w.offsets, w.path_m)
        rate = (w.path_m - w.last_path_m) / w.rod.time_step_s
        w.last_path_m[:] = w.path_m
        stretch = w.path_m - w.tendon_m.reshape(-1)
        w.tension_n[:] = np.maximum(0.0, w.rod.servo_stiffness_n_per_m * stretch
                                    + w.rod.servo_damping_ns_per_m * rate)
        apply_tendon_loads(system.position_collection, system.director_collection, w.start_nodes,
                           w.end_nodes, w.offsets, w.tension_n, system.external_forces,
                           system.external_torques)


class _Simulator(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping):
    pass


class CosseratPlant:
    """The Cosserat plant in simulated time. One owner advances it; `lock` lets an out-of-band
    hold from another thread act between two steps (as drivers.sim.pcc_plant.PccPlant)."""

    _MOTOR_SUBSTEP_S = 0.005

    def __init__(self, params: SimRobotParams, rod: CosseratParams | None = None,
                 start_lengths_m: np.ndarray | None = None, objects=None):
        self.params = params
        self.rod = CosseratParams() if rod is None else rod
        self.objects = objects
        self.lock = threading.RLock()
        n, e = params.sections, self.rod.elements_per_section
        self.start_nodes = np.repeat(np.arange(n) * e, 3).astype(np.int64)
        self.end_nodes = np.repeat(np.arange(1, n + 1) * e, 3).astype(np.int64)
        self.path_m = np.zeros(3 * n)
        self.last_path_m = np.zeros(3 * n)
        self.tension_n = np.zeros(3 * n)
        self.time_s = 0.0
        self._reset(start_lengths_m)

    # ------------------------------------------------------------------ the rod

    @property
    def offsets(self) -> np.ndarray:
        """(3N, 2) eyelet offsets in the material frame (read every step: the simulation panel
        may change the tendon radius error)."""
        r = self.params.true_tendon_radius_m
        if getattr(self, "_offsets_for", None) != r:
            angles = np.tile(TENDON_ANGLES_RAD, self.params.sections)
            self._offsets = np.ascontiguousarray(
                np.stack([r * np.cos(angles), r * np.sin(angles)], axis=1))
            self._offsets_for = r
        return self._offsets

    def _build(self, start_lengths_m: np.ndarray) -> None:
        p, c = self.params, self.rod
        n, e = p.sections, c.elements_per_section
        rest = p.length_max_m
        rod = ea.CosseratRod.straight_rod(
            n * e, np.zeros(3), np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]),
            n * rest, 0.025, c.mass_per_section_kg / (np.pi * 0.025**2 * rest),
            youngs_modulus=1.0, shear_modulus=1.0)
        rod.shear_matrix[0, 0, :] = rod.shear_matrix[1, 1, :] = c.shear_stiffness_n
        rod.shear_matrix[2, 2, :] = c.axial_stiffness_n
        rod.bend_matrix[0, 0, :] = rod.bend_matrix[1, 1, :] = c.bending_stiffness_nm2
        rod.bend_matrix[2, 2, :] = c.torsional_stiffness_nm2
        self.shear0, self.bend0 = rod.shear_matrix.copy(), rod.bend_matrix.copy()
        self._place(rod, start_lengths_m)
        sim = _Simulator()
        sim.append(rod)
        sim.constrain(rod).using(ea.OneEndFixedBC, constrained_position_idx=(0,),
                                 constrained_director_idx=(0,))
        if c.gravity_mps2:
            sim.add_forcing_to(rod).using(ea.GravityForces,
                                          acc_gravity=np.array([0.0, 0.0, c.gravity_mps2]))
        sim.add_forcing_to(rod).using(_Loads, world=self)
        sim.dampen(rod).using(ea.AnalyticalLinearDamper, uniform_damping_constant=c.damping_per_s,
                              time_step=c.time_step_s)
        sim.finalize()
        self._rod, self._sim = rod, sim
        self._stepper = ea.PositionVerlet()
        self._sim_time = np.float64(0.0)

    def _place(self, rod, lengths_m: np.ndarray) -> None:
        """Put the rod on the PCC shape of the tendon lengths, at rest: a start near equilibrium."""
        e = self.rod.elements_per_section
        q = bend_from_lengths(lengths_m, self.params.true_tendon_radius_m)
        frames = frames_along_backbone(q, 2 * e)            # nodes at even, elements at odd
        rod.position_collection[:] = frames[::2, :3, 3].T
        rod.director_collection[:] = np.transpose(frames[1::2, :3, :3], (2, 1, 0))
        rod.velocity_collection[:] = 0.0
        rod.omega_collection[:] = 0.0

    def _reset(self, lengths_m) -> None:
        p = self.params
        start = (np.full((p.sections, 3), p.length_min_m) if lengths_m is None
                 else np.array(lengths_m, float).reshape(p.sections, 3))
        self.motor_m = np.clip(start, p.length_min_m, p.length_max_m)
        self.tendon_m = self.motor_m.copy()     # the motor's end of the tendon, after backlash
        self.setpoint_m = self.motor_m.copy()
        self._build(self.motor_m)
        path_lengths(self._rod.position_collection, self._rod.director_collection,
                     self.start_nodes, self.end_nodes, self.offsets, self.last_path_m)
        for _ in range(int(round(self.rod.settle_s / self.rod.time_step_s))):
            self._sim_time = self._stepper.step(self._sim, self._sim_time, self.rod.time_step_s)

    # ------------------------------------------------------------------ the plant interface

    @property
    def lengths_m(self) -> np.ndarray:
        """(N, 3) the tendon lengths the motors hold (paid out by the motor, after backlash);
        the path through the eyelets is longer by the tendon's stretch, or shorter if slack."""
        return self.tendon_m

    def reset(self, lengths_m: np.ndarray | None = None) -> None:
        with self.lock:
            self._reset(lengths_m)

    def set_setpoint(self, setpoint_m: np.ndarray) -> None:
        with self.lock:
            self.setpoint_m = np.array(setpoint_m, float)

    def advance_to(self, time_s: float) -> None:
        """Integrate the rod and the motors up to time_s (no-op if it is in the past)."""
        with self.lock:
            p, dt = self.params, self.rod.time_step_s
            start = self.time_s
            while self.time_s < time_s - 1e-12:
                h = min(self._MOTOR_SUBSTEP_S, time_s - self.time_s)
                self.motor_m = motor_step(self.motor_m, self.setpoint_m, h,
                                          p.actuator_time_constant_s, p.max_tendon_speed_mps,
                                          p.length_min_m, p.length_max_m, p.motor_deadband_m)
                self.tendon_m = play(self.tendon_m, self.motor_m, p.tendon_backlash_m)
                for _ in range(max(1, int(round(h / dt)))):
                    self._sim_time = self._stepper.step(self._sim, self._sim_time, dt)
                self.time_s += h
            if not np.all(np.isfinite(self._rod.position_collection)):
                raise FloatingPointError("the Cosserat rod diverged: lower [sim.cosserat] "
                                         "time_step_s or raise its damping")
            if self.objects is not None and self.time_s > start:
                self.objects.step(self.true_tip_poses()[-1], self.time_s - start)

    def tendon_path_m(self) -> np.ndarray:
        """(N, 3) the tendons' path lengths through their eyelets now."""
        return self.last_path_m.reshape(self.params.sections, 3).copy()

    def tensions_n(self) -> np.ndarray:
        """(N, 3) tendon tensions at the last step."""
        return self.tension_n.reshape(self.params.sections, 3).copy()

    def true_tip_poses(self) -> np.ndarray:
        """base_T_tip (N, 4, 4): each section's last node, in its last element's frame."""
        with self.lock:
            e = self.rod.elements_per_section
            ends = np.arange(1, self.params.sections + 1) * e
            out = np.tile(np.eye(4), (self.params.sections, 1, 1))
            out[:, :3, 3] = self._rod.position_collection[:, ends].T
            out[:, :3, :3] = np.transpose(self._rod.director_collection[:, :, ends - 1], (2, 1, 0))
            return out

    def backbone(self, spacing_m: float) -> Backbone:
        """The rod's nodes, resampled no coarser than spacing_m, and its section tips."""
        with self.lock:
            points = self._rod.position_collection.T.copy()
        return Backbone(points, self.true_tip_poses()).resampled(spacing_m)
