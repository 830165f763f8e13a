"""The simulated robot: the truth that only the simulation knows.

It is deliberately not the controller's model: the true tendon radius differs from the model's
(tendon_radius_error: every eyelet radius of the tendon map, core.tendon_routing, is off by it),
each tendon follows its setpoint with a first-order lag (time constant tau) under the motor's
speed limit and its length stops, and an optional gravity sag straightens bent sections in
proportion to the load they carry.

Sections of fixed length (the tendon map's fixed_lengths_m: a NiTi or steel backbone) take the
bend of least energy their tendons allow (core.tendon_statics): each tendon's own length is its
motor's plus its slack, a slack tendon pulls nothing, a taut one stretches and pulls, and the
backbone's bending stiffness resists, so a common pull bends nothing and the bend falls short of
the model's tendon map by the tendons' stretch.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from core.backbone import Backbone, pcc_backbone
from core.pcc import chain_transforms
from core.tendon_routing import TendonRouting
from core.tendon_statics import bend_of_lengths
from drivers.sim.motors import motor_step, play

PAPER_BODY_RADIUS_M = 0.025


@dataclass(frozen=True)
class SimRobotParams:
    sections: int = 2
    model_tendon_radius_m: float = 0.02
    tendon_radius_error: float = 0.10      # true radius = model radius * (1 + error)
    actuator_time_constant_s: float = 0.3
    max_tendon_speed_mps: float = 0.02     # the motors' own limit
    # The tendons' stops: one number, or (N, T) one a tendon (routed from the base, a motor's
    # stops are the sums of the sections' ranges along its path).
    length_min_m: float | np.ndarray = 0.08
    length_max_m: float | np.ndarray = 0.20
    gravity_sag: float = 0.0               # fraction of bending lost at the most loaded section
    motor_deadband_m: float = 0.0          # friction: a motor stops this close to its setpoint
    tendon_backlash_m: float = 0.0         # play between a motor and its tendon
    # The model's tendon map; None: three tendons a section at model_tendon_radius_m, routed
    # per section (the paper's robot).
    tendons: TendonRouting | None = None
    # Each section's longest (N,) m, where the stops are a motor's own (the Cosserat plant's
    # rod springs open to it); None: length_max_m, one number for every section.
    section_length_max_m: tuple | None = None
    # Each section's body radius (N,) m (the Cosserat plant scales its stiffness with it);
    # None: the paper's 0.025 m.
    section_body_radius_m: tuple | None = None
    # Sections of fixed length only (core.tendon_statics): the backbone's E I (N m^2), the
    # tendons' stiffness (N/m: their stretch and the backbone's compression), and each tendon's
    # slack (m: one number for every tendon, or (N, T); its length beyond its motor's).
    backbone_bending_stiffness_nm2: float = 2.45e-3      # a NiTi rod of 1 mm (E = 50 GPa)
    tendon_stiffness_n_per_m: float = 1.0e4
    tendon_slack_m: float | tuple = 0.0

    @property
    def rest_lengths_m(self) -> np.ndarray:
        """(N,) each section's longest length (its own, for sections of fixed length)."""
        fixed = self.model_tendons.fixed_lengths_m
        if fixed is not None:
            return np.asarray(fixed, float)
        if self.section_length_max_m is not None:
            return np.asarray(self.section_length_max_m, float)
        if np.ndim(self.length_max_m) != 0:
            raise ValueError("SimRobotParams: give section_length_max_m with a motor's own stops")
        return np.full(self.sections, float(self.length_max_m))

    def start_lengths_m(self) -> np.ndarray:
        """(N, T) where the motors start when nothing says: retracted (each tendon at its
        shortest), or for fixed lengths straight and taut (the model's rest)."""
        rest = self.model_tendons
        if rest.is_fixed_length:
            return rest.lengths(np.zeros((self.sections, 3))).reshape(self.lengths_shape)
        return np.broadcast_to(self.length_min_m, self.lengths_shape).copy()

    @property
    def slack_m(self) -> np.ndarray:
        """(N, T) each tendon's slack: its length beyond what its motor holds."""
        return np.broadcast_to(np.asarray(self.tendon_slack_m, float), self.lengths_shape)

    @property
    def body_radii_m(self) -> np.ndarray:
        """(N,) each section's body radius."""
        if self.section_body_radius_m is None:
            return np.full(self.sections, PAPER_BODY_RADIUS_M)
        return np.asarray(self.section_body_radius_m, float)

    @property
    def true_tendon_radius_m(self) -> float:
        return self.model_tendon_radius_m * (1.0 + self.tendon_radius_error)

    @property
    def model_tendons(self) -> TendonRouting:
        return (TendonRouting.uniform(self.sections, self.model_tendon_radius_m)
                if self.tendons is None else self.tendons)

    @property
    def true_tendons(self) -> TendonRouting:
        """The tendon map of the simulated robot (its radii off the model's)."""
        return self.model_tendons.scaled(1.0 + self.tendon_radius_error)

    @property
    def lengths_shape(self) -> tuple[int, int]:
        """(N, T): the shape of a tendon-length array."""
        return self.sections, self.model_tendons.tendons[0]


class PccPlant:
    """True tendon lengths evolving in simulated time. One owner advances it; `lock` (held by
    every method) lets an out-of-band hold from another thread act between two steps.

    motor_m: where the motors are; lengths_m: the true tendon lengths, which differ from the
    motors' by the backlash."""

    _SUBSTEP_S = 0.005

    def __init__(self, params: SimRobotParams, start_lengths_m: np.ndarray | None = None,
                 objects=None):
        self.params = params
        self._true_tendons = (None, None)   # (the params it is of, the true tendon map)
        self._paths = (None, None)          # (the true map, its paths: fixed lengths only)
        self.objects = objects          # drivers.sim.objects.TaskObjects, or None
        self.lock = threading.RLock()
        self.time_s = 0.0
        self._reset(start_lengths_m)

    def reset(self, lengths_m: np.ndarray | None = None) -> None:
        with self.lock:
            self._reset(lengths_m)

    def _reset(self, lengths_m) -> None:
        p = self.params
        start = p.start_lengths_m() if lengths_m is None else \
            np.array(lengths_m, float).reshape(p.lengths_shape)
        self.lengths_m = np.clip(start, p.length_min_m, p.length_max_m)
        self.motor_m = self.lengths_m.copy()
        self.setpoint_m = self.lengths_m.copy()

    def set_setpoint(self, setpoint_m: np.ndarray) -> None:
        with self.lock:
            self.setpoint_m = np.array(setpoint_m, float)

    def advance_to(self, time_s: float) -> None:
        """Integrate the actuator dynamics up to time_s (no-op if it is in the past)."""
        with self.lock:
            self._advance_to(time_s)

    def _advance_to(self, time_s: float) -> None:
        p = self.params
        start = self.time_s
        while self.time_s < time_s - 1e-12:
            h = min(self._SUBSTEP_S, time_s - self.time_s)
            self.motor_m = motor_step(self.motor_m, self.setpoint_m, h,
                                      p.actuator_time_constant_s, p.max_tendon_speed_mps,
                                      p.length_min_m, p.length_max_m, p.motor_deadband_m)
            self.lengths_m = np.clip(play(self.lengths_m, self.motor_m, p.tendon_backlash_m),
                                     p.length_min_m, p.length_max_m)
            self.time_s += h
        if self.objects is not None and self.time_s > start:
            self.objects.step(self.true_tip_poses()[-1], self.time_s - start)

    def true_bend(self) -> np.ndarray:
        """True bend coordinates (N, 3) of every section, sag included."""
        p = self.params
        with self.lock:
            routing = self._true_map()
            if routing.is_fixed_length:
                q = self._statics(routing, self.lengths_m)
            else:
                q = routing.bend_from_lengths(self.lengths_m)
        if p.gravity_sag:
            load = (p.sections - np.arange(p.sections)) / p.sections
            q = q.copy()
            q[:, 1:] *= (1.0 - p.gravity_sag * load)[:, None]
        return q

    def _statics(self, routing: TendonRouting, lengths_m: np.ndarray) -> np.ndarray:
        """The bend (N, 3) of fixed-length sections whose motors hold lengths_m (N, T)."""
        p = self.params
        fixed = np.asarray(routing.fixed_lengths_m)
        own = lengths_m + p.slack_m
        of, paths = self._paths
        if of is not routing:          # the paths alone (no pretension), made once a map
            paths = routing.paths()
            self._paths = (routing, paths)
        q, _ = bend_of_lengths(paths, fixed, own.ravel(), p.backbone_bending_stiffness_nm2
                               / fixed, p.tendon_stiffness_n_per_m)
        return q

    def _true_map(self) -> TendonRouting:
        """params.true_tendons, made again only when the params change (the simulation panel
        replaces them while the robot runs): its pseudo-inverse is computed once a map."""
        of, routing = self._true_tendons
        if of is not self.params:
            routing = self.params.true_tendons
            self._true_tendons = (self.params, routing)
        return routing

    def true_tip_poses(self) -> np.ndarray:
        """base_T_tip (N, 4, 4) of the true shape."""
        return chain_transforms(self.true_bend())

    def backbone(self, spacing_m: float) -> Backbone:
        """The true shape, sampled no coarser than spacing_m (for the renderer)."""
        return pcc_backbone(self.true_bend(), spacing_m)
