"""A cheap, sound upper bound on how far the tip can be from the base in a given direction: the
solver refuses a goal beyond it before any program runs (most of the goals that no shape
reaches lie there, and proving them unreachable by search took 15-90 ms).

The argument (a relaxation; every step only enlarges the set of tips):
- the tip is the sum of the sections' chords, chord i = s_i sinc(theta_i / 2) along a direction
  at theta_i / 2 from section i's base tangent, which is itself within sum_{k<i} theta_k of the
  base's axis z (the angle between unit vectors obeys the triangle inequality). So the chord's
  angle from z is at most A_i = sum_{k<i} theta_k + theta_i / 2;
- for a goal direction u at the polar angle beta from z, |p| = p . u <= sum_i |chord_i|
  cos(max(0, beta - A_i)) (cos falls on [0, pi]);
- |chord_i| <= S_i(theta_i) sinc(theta_i / 2), with S_i(theta) the longest section length at
  that bend whose tendon parts are all within the section's range (less the solver's margin),
  maximised over the bending direction phi;
- maximise the sum over the bends theta_i in [0, max_bend]: a dynamic programme over the bends
  cut in cells of _CELL_RAD, each cell taking the values that favour the bound (its smallest
  bend for sinc, its largest for A_i, the cell's worst case for S_i), so the grid adds no error.
The tendon hold limits (core.reach) and obstacles are left out: they only shrink the set.

Written here rather than taken from a library: it is a closed-form bound of this robot model's
geometry (a few numpy arrays), not a general reachability computation."""

from __future__ import annotations

import functools

import numpy as np
from numba import njit

from core.robot_model import RobotModel

_CELL_RAD = np.deg2rad(1.0)        # the bends' cells: a coarser grid gives a looser bound, no error
_PHI_STEPS = 360                   # the bending direction's grid for S_i (its error is added)


def section_chord_bounds(parts: np.ndarray, where: np.ndarray, length_max_m: np.ndarray,
                         max_bend_rad: float, length_margin_m: float) -> np.ndarray | None:
    """(N, J) an upper bound of each section's chord length (m) for a bend in cell j
    ([j, j + 1] * _CELL_RAD, J cells up to max_bend_rad), from the tendon map's parts
    (K, 3N) in the bend coordinates, the section of each (K,) and each section's longest
    length (N,) (core.tendon_routing.TendonRouting.parts, RobotModel.length_max_m). None when
    a tendon part depends on another section's shape (no such map is built today; the bound
    then is not used)."""
    n = len(length_max_m)
    cells = max(1, int(np.ceil(max_bend_rad / _CELL_RAD - 1e-9)))
    lo = np.arange(cells) * _CELL_RAD
    hi = np.minimum(lo + _CELL_RAD, max_bend_rad)
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    phi = np.arange(_PHI_STEPS) * (2 * np.pi / _PHI_STEPS)
    u = np.stack([np.cos(phi), np.sin(phi)], axis=1)                   # (F, 2)
    out = np.empty((n, cells))
    for k in range(n):
        rows = parts[where == k]
        others = np.delete(rows, np.s_[3 * k:3 * k + 3], axis=1)
        a, b = rows[:, 3 * k], rows[:, 3 * k + 1:3 * k + 3]           # (T,), (T, 2)
        if not len(rows) or np.any(others != 0.0) or np.any(a <= 0.0):
            return None
        top = length_max_m[k] - length_margin_m
        # a s + theta (b . u) <= top for every part: s <= (top - theta b.u) / a; at the cell's
        # middle bend, plus the cell's half-width and the phi grid's half-step (Lipschitz:
        # |dS/dtheta| <= |b| / a, |dS/dphi| <= theta |b| / a).
        slope = (b @ u.T) / a[:, None]                                 # (T, F)
        lip = np.max(np.linalg.norm(b, axis=1) / a)
        s_mid = np.min(top / a[:, None, None] - mid[None, None, :] * slope[:, :, None],
                       axis=0)                                         # (F, J)
        s_max = np.max(s_mid, axis=0) + lip * (half + hi * np.pi / _PHI_STEPS)
        out[k] = np.maximum(s_max, 0.0) * np.sinc(lo / (2 * np.pi))    # np.sinc(x)=sin(pi x)/(pi x)
    return out


@njit("float64(float64[:, ::1], float64, float64)", cache=True, nogil=True)
def _programme(chords, beta, cell_rad):
    """The dynamic programme over the bends' cells (see the module's docstring). Compiled: as
    numpy windows it took 0.2 ms, most of it the arrays' set-up, for ~10^4 sums."""
    n, cells = chords.shape
    half_cells = 2 * n * cells + 2
    cos = np.empty(half_cells)
    for m in range(half_cells):
        cos[m] = np.cos(min(max(beta - 0.5 * cell_rad * m, 0.0), np.pi))
    value = np.zeros(n * cells + 1)         # the best sum of the sections after a stage
    nxt = np.zeros(n * cells + 1)
    for i in range(n - 1, -1, -1):
        for k in range(i * cells + 1):      # K: whole cells of bend before section i
            best = -np.inf
            for j in range(cells):          # section i's bend in cell j: A_i <= (2K+j+1)/2
                v = chords[i, j] * cos[2 * k + j + 1] + value[k + j + 1]
                if v > best:
                    best = v
            nxt[k] = best
        value, nxt = nxt, value
    return value[0]


class ReachBound:
    """The bound for one robot and one set of limits: bound_m(polar_angle_rad). The table
    (section_chord_bounds) is made once (~1 ms); a bound then takes some 20 us."""

    def __init__(self, chords: np.ndarray):
        self.chords = np.ascontiguousarray(chords, dtype=float)          # (N, J)

    def bound_m(self, polar_angle_rad: float) -> float:
        """The bound on |tip| (m) for a tip at polar_angle_rad from the base's axis z (0: along
        it, pi: straight back)."""
        return float(_programme(self.chords, float(polar_angle_rad), _CELL_RAD))


def reach_bound_for(robot: RobotModel, max_bend_rad: float,
                    length_margin_m: float) -> ReachBound | None:
    """The robot's ReachBound under these limits, made once for each distinct robot (the last
    32 kept); None when section_chord_bounds cannot bound its map. Sections of fixed length:
    each chord is its length's at the cell's smallest bend (its parts' limits left out: the
    bound is only looser)."""
    if robot.fixed_lengths_m is not None:
        return _fixed(tuple(robot.fixed_lengths_m), float(max_bend_rad))
    parts, where = robot.tendons.parts()
    parts = np.ascontiguousarray(parts, dtype=float)
    return _cached(parts.tobytes(), parts.shape,
                   np.ascontiguousarray(where, dtype=np.int64).tobytes(),
                   np.ascontiguousarray(robot.length_max_m, dtype=float).tobytes(),
                   float(max_bend_rad), float(length_margin_m))


@functools.lru_cache(maxsize=32)
def _fixed(lengths_m: tuple, max_bend_rad: float) -> ReachBound:
    cells = max(1, int(np.ceil(max_bend_rad / _CELL_RAD - 1e-9)))
    lo = np.arange(cells) * _CELL_RAD
    return ReachBound(np.asarray(lengths_m)[:, None] * np.sinc(lo / (2 * np.pi))[None, :])


@functools.lru_cache(maxsize=32)
def _cached(parts, shape, where, length_max, max_bend_rad, length_margin_m):
    chords = section_chord_bounds(np.frombuffer(parts).reshape(shape),
                                  np.frombuffer(where, dtype=np.int64),
                                  np.frombuffer(length_max), max_bend_rad, length_margin_m)
    return None if chords is None else ReachBound(chords)
