"""Slack-aware statics of inextensible sections: the bend that tendons of given lengths hold.

An inextensible section (a superelastic NiTi or spring-steel backbone with spacer disks) keeps
its length L_k whatever its tendons do; its state is its bending vector w_k = theta_k (cos phi_k,
sin phi_k) (core.pcc's bend coordinates with s_k = L_k). A tendon's path through the sections
is l_j(w) = sum over its sections k of (L_k - d_k (cos psi, sin psi) . w_k) (core.tendon_routing's
rows), so l(w) = c + A w with c the straight robot's paths and A the rows' bending columns.

A tendon can pull but not push. Given each tendon's length a_j (its motor's: the length at zero
displacement, plus its slack, less its pull), the tendon is taut where its path is longer than
it, stretched by e_j = max(0, l_j(w) - a_j) (its own stretch and the backbone's compression,
lumped), and slack elsewhere, with no force. The robot takes the bend of least energy

    E(w) = 1/2 sum_k K_k |w_k|^2 + 1/2 sum_j k_j e_j(w)^2,

K_k = E I_k / L_k (N m/rad) the section's bending stiffness, k_j (N/m) the tendon's. Its
minimiser balances the moments: K_k w_k = sum_j tau_j d_k (cos psi, sin psi) over the tendons in
section k, tau_j = k_j e_j >= 0 the tendon's tension: a tendon routed from the base bends every
section it passes through (the sections couple), a slack one bends none. Only the ratios of the
stiffnesses shape the robot: pulling all three tendons of a section equally stretches them and
bends nothing (pretension), where an extensible model would read a shorter section.

E is convex and piecewise quadratic, so a Newton step on the taut set (the generalised Hessian)
with a backtracking line search finds the minimiser in a few steps; rows are solved together.
Written here rather than with scipy.optimize: thousands of small problems a call (identify's
least squares solves every recorded row at every trial), where a per-row minimiser would take
seconds, and Newton's taut-set solve is exact once the taut set is right.
"""

from __future__ import annotations

import numpy as np

from core.tendon_routing import TendonRouting

MAX_NEWTON_STEPS = 60
MAX_HALVINGS = 30


def bending_columns(routing: TendonRouting) -> tuple[np.ndarray, np.ndarray]:
    """(A (J, 2N), S (J, N)): the routing's rows split into their bending columns (wx_k, wy_k
    of every section) and their length columns (s_k): a path is S L + A w."""
    m = routing.matrix()
    return m[:, routing.bend_columns()], m[:, 0::3]


def energy(routing: TendonRouting, section_lengths_m, tendon_lengths_m, bending_stiffness_nm,
           tendon_stiffness_n_per_m, bend_w) -> np.ndarray:
    """E(w) (...,) J of bending vectors w (..., N, 2) (the module's energy: what bend_of_lengths
    minimises)."""
    a, s = bending_columns(routing)
    w = np.asarray(bend_w, float).reshape(*np.shape(bend_w)[:-2], -1)
    b = np.asarray(tendon_lengths_m, float) - s @ np.asarray(section_lengths_m, float)
    return _energy(w, a, b, np.repeat(np.asarray(bending_stiffness_nm, float), 2),
                   np.broadcast_to(np.asarray(tendon_stiffness_n_per_m, float), (a.shape[0],)))


def _energy(w, a, b, k_bend, k_tendon) -> np.ndarray:
    """E (...,) of bends w (..., 2N), A (J, 2N), b (..., J) (e = max(0, A w - b)), K (2N,) and
    k (J,)."""
    stretch = np.maximum(0.0, w @ a.T - b)
    return 0.5 * (w ** 2 @ k_bend) + 0.5 * (stretch ** 2 @ k_tendon)


def bend_of_lengths(routing: TendonRouting, section_lengths_m, tendon_lengths_m,
                    bending_stiffness_nm, tendon_stiffness_n_per_m
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The bend of least energy and its tensions.

    routing: the tendon map (J = sum T_i tendons, matrix()'s order); section_lengths_m (N,);
    tendon_lengths_m (..., J) m, each tendon's own length (taut beyond its path's);
    bending_stiffness_nm (N,) K_k N m/rad; tendon_stiffness_n_per_m: one number or (J,) N/m.
    Returns (q (..., N, 3) bend coordinates with s = the section lengths, tension_n (..., J),
    zero on a slack tendon)."""
    a, s = bending_columns(routing)
    n, j = routing.sections, a.shape[0]
    lengths = np.asarray(section_lengths_m, float)
    given = np.asarray(tendon_lengths_m, float)
    shape = given.shape[:-1]
    b = given.reshape(-1, j) - s @ lengths                # (R, J): e = max(0, A w - b)
    k_bend = np.repeat(np.asarray(bending_stiffness_nm, float), 2)          # (2N,)
    k_tendon = np.broadcast_to(np.asarray(tendon_stiffness_n_per_m, float), (j,))
    if np.any(k_bend <= 0) or np.any(k_tendon <= 0):
        raise ValueError("the stiffnesses must be > 0")

    w = np.zeros((len(b), 2 * n))
    e_w = _energy(w, a, b, k_bend, k_tendon)
    active = np.ones(len(b), bool)
    for _ in range(MAX_NEWTON_STEPS):
        rows = np.flatnonzero(active)
        if not len(rows):
            break
        wr, br = w[rows], b[rows]
        taut = (wr @ a.T - br) > 0                                           # (r, J)
        kt = taut * k_tendon
        hessian = np.einsum("ji,rj,jk->rik", a, kt, a) + np.diag(k_bend)
        target = np.linalg.solve(hessian, np.einsum("ji,rj->ri", a, kt * br)[..., None])[..., 0]
        step = target - wr
        # Backtrack where the full step does not lower E (a taut set that changes across it).
        t = np.ones(len(rows))
        e_old = e_w[rows]
        e_new = _energy(wr + step, a, br, k_bend, k_tendon)
        for _ in range(MAX_HALVINGS):
            worse = e_new > e_old + 1e-15 * np.maximum(1.0, np.abs(e_old))
            if not np.any(worse):
                break
            t[worse] *= 0.5
            e_new[worse] = _energy(wr[worse] + t[worse, None] * step[worse], a, br[worse],
                                   k_bend, k_tendon)
        w[rows] = wr + t[:, None] * step
        e_w[rows] = e_new
        # Done where the full Newton step kept the taut set: the exact minimiser.
        same = np.all(((w[rows] @ a.T - br) > 0) == taut, axis=1)
        small = np.linalg.norm(step, axis=1) <= 1e-13 * (1.0 + np.linalg.norm(wr, axis=1))
        active[rows[(same & (t == 1.0)) | small]] = False
    tension = np.maximum(0.0, w @ a.T - b) * k_tendon
    q = np.empty((len(b), n, 3))
    q[:, :, 0] = lengths
    q[:, :, 1:] = w.reshape(-1, n, 2)
    return q.reshape(*shape, n, 3), tension.reshape(*shape, j)
