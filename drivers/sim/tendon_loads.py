"""Tendons routed through eyelets on a Cosserat rod: their path lengths and the loads they put on
the rod. numba, because the rod's time step is 1e-4 s and this runs at every step.

A tendon is a chain of eyelets, from its anchor to its termination. Eyelet e sits at node n_e of
the rod, at the offset o_e = (ox_e, oy_e, 0) in the material frame of the element q_e it is
fixed to: P_e = x_{n_e} + Q_{q_e}^T o_e. A tendon of one section has an eyelet on every node of
it (on the element that starts at the node; the last node uses the element that ends there). A
tendon routed through sections of other radii has two eyelets at each junction node, one on
each side's element at each side's radius: a radial step, as the eyelet plates at a joint make.
Pulled with tension T >= 0 the tendon pulls each eyelet along the two segments that meet there:
    f_e = T (t_e - t_{e-1}),   t_e = unit(P_{e+1} - P_e),
with f = T t at the anchor and -T t at the termination, and the torque o_e x f_e about the node,
on the eyelet's element. Without gravity this gives the rod a moment T d about its cross-section,
the same in every element: a constant-curvature section, as PCC assumes.

Eyelets come as flat arrays of all tendons' (node, element, offset), tendon t's being
first[t]:first[t + 1] (drivers.sim.cosserat_plant.eyelet_chains builds them).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def _eyelet(positions, directors, node, element, ox, oy, out):
    """Eyelet position (3,) at node with material offset (ox, oy, 0) on element: x + Q^T o."""
    for i in range(3):
        out[i] = positions[i, node] + directors[0, i, element] * ox + directors[1, i, element] * oy


@numba.njit(cache=True)
def path_lengths(positions, directors, first, nodes, elements, offsets, out):
    """Path length (m) of every tendon into out (T,).

    positions (3, n+1) and directors (3, 3, n) as PyElastica stores them (directors[k] is d_k in
    lab coordinates); first (T+1,) int, tendon t's eyelets are first[t]:first[t+1] of nodes (E,)
    int, elements (E,) int and offsets (E, 2) material x, y.
    """
    p0 = np.empty(3)
    p1 = np.empty(3)
    for t in range(first.shape[0] - 1):
        a, b = first[t], first[t + 1]
        _eyelet(positions, directors, nodes[a], elements[a], offsets[a, 0], offsets[a, 1], p0)
        total = 0.0
        for e in range(a + 1, b):
            _eyelet(positions, directors, nodes[e], elements[e], offsets[e, 0], offsets[e, 1], p1)
            total += np.sqrt((p1[0] - p0[0]) ** 2 + (p1[1] - p0[1]) ** 2 + (p1[2] - p0[2]) ** 2)
            p0[:] = p1
        out[t] = total


@numba.njit(cache=True)
def apply_tendon_loads(positions, directors, first, nodes, elements, offsets, tensions,
                       external_forces, external_torques):
    """Add every tendon's eyelet forces (lab frame) to external_forces (3, n+1) and their
    torques (material frame, as PyElastica wants them) to external_torques (3, n)."""
    here = np.empty(3)
    nxt = np.empty(3)
    t_in = np.zeros(3)
    t_out = np.zeros(3)
    f = np.empty(3)
    for t in range(first.shape[0] - 1):
        tension = tensions[t]
        if tension <= 0.0:
            continue
        a, b = first[t], first[t + 1]
        t_in[:] = 0.0
        _eyelet(positions, directors, nodes[a], elements[a], offsets[a, 0], offsets[a, 1], here)
        for e in range(a, b):
            j, element = nodes[e], elements[e]
            if e + 1 < b:
                _eyelet(positions, directors, nodes[e + 1], elements[e + 1], offsets[e + 1, 0],
                        offsets[e + 1, 1], nxt)
                norm = np.sqrt((nxt[0] - here[0]) ** 2 + (nxt[1] - here[1]) ** 2
                               + (nxt[2] - here[2]) ** 2) + 1e-15
                for i in range(3):
                    t_out[i] = (nxt[i] - here[i]) / norm
            else:
                t_out[:] = 0.0
            for i in range(3):
                f[i] = tension * (t_out[i] - t_in[i])
                external_forces[i, j] += f[i]
            # torque about the node: o x f, o = here - x_j, then into the element's material frame
            o0 = here[0] - positions[0, j]
            o1 = here[1] - positions[1, j]
            o2 = here[2] - positions[2, j]
            c0 = o1 * f[2] - o2 * f[1]
            c1 = o2 * f[0] - o0 * f[2]
            c2 = o0 * f[1] - o1 * f[0]
            for k in range(3):
                external_torques[k, element] += (directors[k, 0, element] * c0
                                                 + directors[k, 1, element] * c1
                                                 + directors[k, 2, element] * c2)
            t_in[:] = t_out
            here[:] = nxt
