"""Tendons routed through eyelets on a Cosserat rod: their path lengths and the loads they put on
the rod. numba, because the rod's time step is 1e-4 s and this runs at every step.

A tendon t runs from node a_t to node b_t of the rod through one eyelet per node, at the offset
d (cos psi_t, sin psi_t, 0) in the material frame of the element the eyelet is fixed to (the
element that starts at the node; the last node uses the element that ends there). Pulled with
tension T >= 0 it pulls each eyelet along the two tendon segments that meet there:
    f_j = T (t_j - t_{j-1}),   t_j = unit(P_{j+1} - P_j),
with f_a = T t_a at the anchor and f_b = -T t_{b-1} at the termination, and the torque o_j x f_j
about the node (o_j the eyelet's offset). Without gravity this gives the rod a moment T d about
its cross-section, the same in every element: a constant-curvature section, as PCC assumes.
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
def path_lengths(positions, directors, start_nodes, end_nodes, offsets, out):
    """Path length (m) of every tendon into out (T,).

    positions (3, n+1) and directors (3, 3, n) as PyElastica stores them (directors[k] is d_k in
    lab coordinates), start_nodes / end_nodes (T,) int, offsets (T, 2) material x, y of the eyelets.
    """
    p0 = np.empty(3)
    p1 = np.empty(3)
    n_elements = directors.shape[2]
    for t in range(start_nodes.shape[0]):
        a, b = start_nodes[t], end_nodes[t]
        ox, oy = offsets[t, 0], offsets[t, 1]
        _eyelet(positions, directors, a, min(a, n_elements - 1), ox, oy, p0)
        total = 0.0
        for j in range(a + 1, b + 1):
            _eyelet(positions, directors, j, min(j, n_elements - 1) if j < b else j - 1,
                    ox, oy, p1)
            total += np.sqrt((p1[0] - p0[0]) ** 2 + (p1[1] - p0[1]) ** 2 + (p1[2] - p0[2]) ** 2)
            p0[:] = p1
        out[t] = total


@numba.njit(cache=True)
def apply_tendon_loads(positions, directors, start_nodes, end_nodes, offsets, tensions,
                       external_forces, external_torques):
    """Add every tendon's eyelet forces (lab frame) to external_forces (3, n+1) and their
    torques (material frame, as PyElastica wants them) to external_torques (3, n)."""
    n_elements = directors.shape[2]
    prev = np.empty(3)
    here = np.empty(3)
    nxt = np.empty(3)
    t_in = np.zeros(3)
    t_out = np.zeros(3)
    f = np.empty(3)
    for t in range(start_nodes.shape[0]):
        tension = tensions[t]
        if tension <= 0.0:
            continue
        a, b = start_nodes[t], end_nodes[t]
        ox, oy = offsets[t, 0], offsets[t, 1]
        for j in range(a, b + 1):
            element = min(j, n_elements - 1) if j < b else j - 1
            _eyelet(positions, directors, j, element, ox, oy, here)
            if j < b:
                next_element = min(j + 1, n_elements - 1) if j + 1 < b else j
                _eyelet(positions, directors, j + 1, next_element, ox, oy, nxt)
                norm = np.sqrt((nxt[0] - here[0]) ** 2 + (nxt[1] - here[1]) ** 2
                               + (nxt[2] - here[2]) ** 2) + 1e-15
                for i in range(3):
                    t_out[i] = (nxt[i] - here[i]) / norm
            else:
                t_out[:] = 0.0
            if j == a:
                t_in[:] = 0.0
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
            prev[:] = here
