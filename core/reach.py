"""Which shapes an extensible tendon-driven section can hold: the length-bending coupling.

The tension that bends a section also shortens it, and tendons cannot push. A section of rest
length L0 (its length with every tendon slack) shortened to s needs a total tension F that
grows with L0 - s, and bending it by theta needs a moment that grows with theta; three tendons
with T_i >= 0 and sum T_i = F can make any moment inside a triangle of size ~ F. For a linear
section (axial stiffness EA, bending stiffness EI, tendons at radius d) this is, exactly and
linearly in the tendon lengths l_j (mean s):

    l_j - s <= k (L0 - s)   for every tendon j,     k = d^2 EA / (2 EI),

that is, no tendon may be longer than the centreline by more than k times the section's
shortening: the longest tendon is the one that goes slack. At L0 the section can only be
straight; far from it, the length stops bind first. (In bend coordinates it reads
w . nu_j <= (k / d)(L0 - s) with nu_j pointing away from tendon j.)

Gravity: the robot hangs along its base's +z. The weight of a section and of everything beyond
it is a torque tau about the section's base that its tendons must also hold, and a pull W along
its axis that they must also take up (which enlarges what they can do). With c_g = d L0 / EI:

    l_j - s <= k (L0 - s) + c_g (B(tau) . nu_j + (d / 2) W),   B(tau) = (tau_y, -tau_x),

B(tau) being the bend the torque would cause, in the section's base frame. Each section's mass
is taken at its arc's midpoint. k, L0 and c_g are identified from the plant
(app.runs.reach_identification) and stored in the robot file; without them the model has no
coupling (the PCC box of tendon lengths). It holds for three tendons a section at the paper's
angles, each anchored at its own section's base; the radius d may differ between sections
(a radius argument is one number, or (N,) one a section).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.pcc import chain_transforms, section_tip_position
from core.tendons import TENDON_ANGLES_RAD, arc_from_lengths, bend_from_lengths

GRAVITY_MPS2 = 9.81
_NU = -np.stack([np.cos(TENDON_ANGLES_RAD), np.sin(TENDON_ANGLES_RAD)], axis=1)  # (3, 2)


@dataclass(frozen=True)
class Reach:
    rest_length_m: float      # L0: a section's length with every tendon slack
    bend_coupling: float      # k: how far past the centreline a tendon may be, per m shortened
    gravity_coupling_m_per_nm: float = 0.0   # c_g = d L0 / EI
    section_mass_kg: float = 0.0

    def gravity_terms_m(self, lengths_m, tendon_radius_m: float) -> np.ndarray:
        """(N, 3): what gravity adds to each tendon's margin (negative: it takes away)."""
        l = np.atleast_2d(np.asarray(lengths_m, float))
        n = len(l)
        if not (self.gravity_coupling_m_per_nm and self.section_mass_kg):
            return np.zeros((n, 3))
        radii = _radii(tendon_radius_m, n)
        q = np.array([bend_from_lengths(l[k], radii[k]) for k in range(n)])
        tips = chain_transforms(q)
        bases = np.concatenate([np.eye(4)[None], tips[:-1]])
        # Each section's mass at its arc's midpoint, in the base frame.
        mids = np.array([bases[k, :3, :3] @ section_tip_position(q[k] / 2) + bases[k, :3, 3]
                         for k in range(n)])
        weight = np.array([0.0, 0.0, self.section_mass_kg * GRAVITY_MPS2])
        out = np.empty((n, 3))
        for k in range(n):
            r = mids[k:] - bases[k, :3, 3]
            tau = bases[k, :3, :3].T @ np.cross(r, weight).sum(axis=0)
            pull = bases[k, :3, :3].T @ (weight * (n - k))
            bend = np.array([tau[1], -tau[0]])
            out[k] = self.gravity_coupling_m_per_nm * (_NU @ bend + 0.5 * radii[k] * pull[2])
        return out

    def holding_margins_m(self, lengths_m, tendon_radius_m: float) -> np.ndarray:
        """(N, 3): margins_m with gravity's part: negative where a tendon would go slack."""
        return self.margins_m(lengths_m) + self.gravity_terms_m(lengths_m, tendon_radius_m)

    def margins_m(self, lengths_m) -> np.ndarray:
        """(N, 3): how much each tendon could still lengthen before it goes slack; negative
        when the shape cannot be held."""
        l = np.atleast_2d(np.asarray(lengths_m, float))
        s = l.mean(axis=1, keepdims=True)
        return s + self.bend_coupling * (self.rest_length_m - s) - l

    def linear_rows(self, sections: int) -> tuple[np.ndarray, np.ndarray]:
        """(G (3N, 3N), h (3N,)) with margins_m(l).ravel() = G @ l.ravel() + h."""
        k = self.bend_coupling
        block = np.full((3, 3), (1.0 - k) / 3.0) - np.eye(3)
        g = np.kron(np.eye(sections), block)
        return g, np.full(3 * sections, k * self.rest_length_m)

    def max_bend_rad(self, length_m: float, direction_rad: float, tendon_radius_m: float
                     ) -> float:
        """The most a section of this length can bend towards direction_rad (PCC phi)."""
        # l_j - s = -theta d cos(phi - psi_j): the tendon furthest from the bend is the longest.
        worst = float(np.max(-np.cos(direction_rad - TENDON_ANGLES_RAD)))
        return max(0.0, self.bend_coupling * (self.rest_length_m - length_m)
                   / (tendon_radius_m * worst))

    def problems(self, lengths_m, tendon_radius_m: float, margin_m: float = 0.0) -> list[str]:
        """One sentence per section whose shape its tendons cannot hold (empty if all can)."""
        l = np.atleast_2d(np.asarray(lengths_m, float))
        out = []
        radii = _radii(tendon_radius_m, len(l))
        gravity = self.gravity_terms_m(l, radii)
        for k, margins in enumerate(self.margins_m(l) + gravity):
            if np.min(margins) >= margin_m:
                continue
            s, kappa, phi = (float(v) for v in arc_from_lengths(l[k], radii[k]))
            j = int(np.argmin(margins))
            if gravity[k, j] < 0 and margins[j] - gravity[k, j] >= margin_m:
                out.append(f"section {k + 1} cannot hold its shape against the weight it "
                           f"carries: tendon {j + 1} would go slack")
                continue
            most = self.max_bend_rad(s, phi, radii[k])
            out.append(
                f"section {k + 1} cannot hold its shape: at {s * 1e3:.0f} mm long it bends at "
                f"most {np.rad2deg(most):.0f} deg towards {np.rad2deg(phi) % 360:.0f} deg, not "
                f"{np.rad2deg(kappa * s):.0f} (the tension that bends it also shortens it; "
                f"tendon {j + 1} would go slack)")
        return out


def _radii(tendon_radius_m, sections: int) -> np.ndarray:
    return np.broadcast_to(np.asarray(tendon_radius_m, float), (sections,))


def fit_reach(edges, tendon_radius_m: float, section_mass_kg: float = 0.0
              ) -> tuple[Reach, np.ndarray]:
    """The Reach that best explains shapes on the edge of the reachable set. edges: a list of
    (tendon lengths (N, 3) of a shape whose first section is held by some tendons with the
    others just slack, those slack tendons' indices). On the edge, for each slack tendon j,

        l_j - s = k L0 - k s + c_g G_j      (G_j: gravity's term with c_g = 1),

    linear least squares in (k L0, k, c_g); c_g only with a section mass. Returns the Reach and
    rows (s, l_j - s, fitted l_j - s) in m."""
    with_gravity = bool(section_mass_kg)
    unit = Reach(1.0, 1.0, 1.0, section_mass_kg)
    rows, rhs = [], []
    for lengths, slack in edges:
        l = np.atleast_2d(np.asarray(lengths, float))
        s = l[0].mean()
        g = unit.gravity_terms_m(l, tendon_radius_m)[0]
        for j in slack:
            rows.append([1.0, -s, g[j]] if with_gravity else [1.0, -s])
            rhs.append(l[0, j] - s)
    a, b = np.array(rows), np.array(rhs)
    coef, *_ = np.linalg.lstsq(a, b, rcond=None)
    k = float(coef[1])
    reach = Reach(float(coef[0] / k), k, float(coef[2]) if with_gravity else 0.0,
                  section_mass_kg)
    return reach, np.stack([-a[:, 1], b, a @ coef], axis=1)
