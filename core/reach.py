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
w . nu_j <= (k / d)(L0 - s) with nu_j pointing away from tendon j.) k and L0 are identified
from the plant (app.reach_identification) and stored in the robot file; without them the
model has no coupling (the PCC box of tendon lengths).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.tendons import TENDON_ANGLES_RAD


@dataclass(frozen=True)
class Reach:
    rest_length_m: float      # L0: a section's length with every tendon slack
    bend_coupling: float      # k: how far past the centreline a tendon may be, per m shortened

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
        from core.tendons import arc_from_lengths

        l = np.atleast_2d(np.asarray(lengths_m, float))
        out = []
        for k, margins in enumerate(self.margins_m(l)):
            if np.min(margins) >= margin_m:
                continue
            s, kappa, phi = (float(v) for v in arc_from_lengths(l[k], tendon_radius_m))
            most = self.max_bend_rad(s, phi, tendon_radius_m)
            out.append(
                f"section {k + 1} cannot hold its shape: at {s * 1e3:.0f} mm long it bends at "
                f"most {np.rad2deg(most):.0f} deg towards {np.rad2deg(phi) % 360:.0f} deg, not "
                f"{np.rad2deg(kappa * s):.0f} (the tension that bends it also shortens it; "
                f"tendon {int(np.argmin(margins)) + 1} would go slack)")
        return out


def fit_reach(rest_length_m: float, edge_lengths_m: np.ndarray) -> Reach:
    """The coupling k that best explains shapes on the edge of the reachable set: edge_lengths_m
    (M, 3) tendon paths of sections held by some tendons with the others just slack (for each,
    max_j (l_j - s) = k (L0 - s)). Least squares through the origin."""
    l = np.atleast_2d(np.asarray(edge_lengths_m, float))
    s = l.mean(axis=1)
    excess = np.max(l - s[:, None], axis=1)
    shortening = rest_length_m - s
    k = float(excess @ shortening / (shortening @ shortening))
    return Reach(rest_length_m, k)
