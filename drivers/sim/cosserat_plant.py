"""A plant the controller was not built on: the robot as a soft, extensible Cosserat rod
(PyElastica 1.0), hanging from its base, each section bent and compressed by the tendons that
length-controlled motors pull. A robot of fixed-length sections (the tendon map's
fixed_lengths_m) is a stiff rod instead (NiTi or steel with spacer disks): each section's rest
length its own, [sim.cosserat]'s stiffnesses the rod's, not scaled with the disks' radius;
every tendon's slack ([sim] tendon_slack_m) is its length beyond what its motor holds.

- One rod, `elements_per_section` elements per section, each section's rest length its longest
  (an origami module springs open when its tendons go slack), its radius the section's body
  radius and its stiffness scaled with it (drivers.sim.cosserat_params).
- The tendons are routed as the model's tendon map says (core.tendon_routing: three or four a
  section, at each section's own angles and eyelet radius, anchored at their own section's base
  or run from the robot's base through every section below), through an eyelet on every element
  (drivers.sim.tendon_loads), at the true radii (the model's x (1 + [sim] tendon_radius_error)).
  A tendon routed from the base loads every section it passes through: the proximal sections
  carry the distal sections' tensions, as on a real bench.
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
from core.tendon_routing import TendonRouting
from drivers.sim.cosserat_params import CosseratParams
from drivers.sim.motors import motor_step, play
from drivers.sim.pcc_plant import PAPER_BODY_RADIUS_M, SimRobotParams
from drivers.sim.tendon_loads import apply_tendon_loads, path_lengths


def eyelet_chains(routing: TendonRouting, elements_per_section: int):
    """Every tendon's eyelets on the rod, as drivers.sim.tendon_loads takes them: (first (T+1,),
    nodes (E,), elements (E,), offsets (E, 2) m, steps_m (T,)), the tendons in the map's order.
    A tendon's eyelets run from its anchor (its own section's base, or the robot's base) to its
    section's tip, one a node, each on the element that starts there (the last one on the
    element that ends there) at that element's section's radius; at a junction between
    sections of other radii, a second eyelet on the element that ends there, at its radius.
    steps_m: the radial steps' length in each tendon's path (the sections' radii differences at
    its junctions), which the tendon map does not count."""
    e = elements_per_section
    first, nodes, elements, offsets, steps = [0], [], [], [], []
    angles = [psi for section_angles in routing.angles_rad for psi in section_angles]
    for psi, sections in zip(angles, routing.path_sections(), strict=True):
        direction = np.array([np.cos(psi), np.sin(psi)])
        step = 0.0
        for k in sections:
            d = routing.radii_m[k]
            if k > sections[0] and routing.radii_m[k - 1] != d:
                nodes.append(k * e)
                elements.append(k * e - 1)
                offsets.append(routing.radii_m[k - 1] * direction)
                step += abs(routing.radii_m[k - 1] - d)
            for j in range(k * e, (k + 1) * e):
                nodes.append(j)
                elements.append(j)
                offsets.append(d * direction)
        end = (sections[-1] + 1) * e
        nodes.append(end)
        elements.append(end - 1)
        offsets.append(routing.radii_m[sections[-1]] * direction)
        first.append(len(nodes))
        steps.append(step)
    return (np.array(first, np.int64), np.array(nodes, np.int64), np.array(elements, np.int64),
            np.ascontiguousarray(np.array(offsets, float).reshape(-1, 2)), np.array(steps))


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
        first, nodes, elements, offsets, steps = w.eyelets
        path_lengths(system.position_collection, system.director_collection, first, nodes,
                     elements, offsets, w.path_m)
        w.path_m -= steps
        rate = (w.path_m - w.last_path_m) / w.rod.time_step_s
        w.last_path_m[:] = w.path_m
        stretch = w.path_m - w.tendon_m.reshape(-1) - w.slack_m
        w.tension_n[:] = np.maximum(0.0, w.rod.servo_stiffness_n_per_m * stretch
                                    + w.rod.servo_damping_ns_per_m * rate)
        apply_tendon_loads(system.position_collection, system.director_collection, first, nodes,
                           elements, offsets, w.tension_n, system.external_forces,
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
        self._eyelets = (None, None)        # (the params they are of, eyelet_chains(...))
        tendons = sum(params.true_tendons.tendons)
        self.path_m = np.zeros(tendons)
        self.last_path_m = np.zeros(tendons)
        self.tension_n = np.zeros(tendons)
        self._slack = (None, None)          # (the params it is of, each tendon's slack)
        self.time_s = 0.0
        self._reset(start_lengths_m)

    # ------------------------------------------------------------------ the rod

    @property
    def slack_m(self) -> np.ndarray:
        """(sum T_i,) each tendon's slack, its length beyond its motor's (made again when the
        params change, as eyelets)."""
        of, slack = self._slack
        if of is not self.params:
            slack = self.params.slack_m.reshape(-1).copy()
            self._slack = (self.params, slack)
        return slack

    @property
    def eyelets(self) -> tuple:
        """eyelet_chains of the true tendon map, made again when the params change (the
        simulation panel may replace them, and the tendon radius error with them)."""
        of, chains = self._eyelets
        if of is not self.params:
            chains = eyelet_chains(self.params.true_tendons, self.rod.elements_per_section)
            self._eyelets = (self.params, chains)
        return chains

    def _build(self, start_lengths_m: np.ndarray) -> None:
        p, c = self.params, self.rod
        n, e = p.sections, c.elements_per_section
        rest = np.repeat(p.rest_lengths_m, e) / e        # (n e,) each element's rest length
        radius = np.repeat(p.body_radii_m, e)
        nodes = np.zeros((3, n * e + 1))
        nodes[2, 1:] = np.cumsum(rest)
        rod = ea.CosseratRod.straight_rod(
            n * e, np.zeros(3), np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]),
            float(nodes[2, -1]), radius, c.mass_per_section_kg / (np.pi * radius**2 * rest * e),
            youngs_modulus=1.0, shear_modulus=1.0, position=nodes)
        # A thin-walled module: a section's stretch and shear stiffness grow with its radius,
        # its bending and torsion stiffness with the radius cubed (the defaults are the paper's
        # 25 mm module's); on the joints between elements, the mean of the two. Sections of
        # fixed length are a rod (NiTi, steel) with spacer disks: [sim.cosserat]'s stiffnesses
        # are the rod's own, whatever the disks' radius.
        fixed = p.model_tendons.is_fixed_length
        scale = np.ones_like(radius) if fixed else radius / PAPER_BODY_RADIUS_M
        joint = (scale[1:] ** 3 + scale[:-1] ** 3) / 2
        rod.shear_matrix[0, 0, :] = rod.shear_matrix[1, 1, :] = c.shear_stiffness_n * scale
        rod.shear_matrix[2, 2, :] = c.axial_stiffness_n * scale
        rod.bend_matrix[0, 0, :] = rod.bend_matrix[1, 1, :] = c.bending_stiffness_nm2 * joint
        rod.bend_matrix[2, 2, :] = c.torsional_stiffness_nm2 * joint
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
        q = self.params.true_tendons.bend_from_lengths(lengths_m)
        frames = frames_along_backbone(q, 2 * e)            # nodes at even, elements at odd
        rod.position_collection[:] = frames[::2, :3, 3].T
        rod.director_collection[:] = np.transpose(frames[1::2, :3, :3], (2, 1, 0))
        rod.velocity_collection[:] = 0.0
        rod.omega_collection[:] = 0.0

    def _reset(self, lengths_m) -> None:
        p = self.params
        start = p.start_lengths_m() if lengths_m is None else \
            np.array(lengths_m, float).reshape(p.lengths_shape)
        self.motor_m = np.clip(start, p.length_min_m, p.length_max_m)
        self.tendon_m = self.motor_m.copy()     # the motor's end of the tendon, after backlash
        self.setpoint_m = self.motor_m.copy()
        self._build(self.motor_m)
        first, nodes, elements, offsets, steps = self.eyelets
        path_lengths(self._rod.position_collection, self._rod.director_collection, first, nodes,
                     elements, offsets, self.last_path_m)
        self.last_path_m -= steps
        for _ in range(int(round(self.rod.settle_s / self.rod.time_step_s))):
            self._sim_time = self._stepper.step(self._sim, self._sim_time, self.rod.time_step_s)

    # ------------------------------------------------------------------ the plant interface

    @property
    def lengths_m(self) -> np.ndarray:
        """(N, T) the tendon lengths the motors hold (paid out by the motor, after backlash);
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
        """(N, T) the tendons' path lengths through their eyelets now (less the radial steps at
        the junctions of sections of other radii, which no tendon length counts)."""
        return self.last_path_m.reshape(self.params.lengths_shape).copy()

    def tensions_n(self) -> np.ndarray:
        """(N, T) tendon tensions at the last step."""
        return self.tension_n.reshape(self.params.lengths_shape).copy()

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
