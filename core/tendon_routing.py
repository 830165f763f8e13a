"""Tendon lengths of a robot whose sections differ and whose tendons may run from the base.

The model's tendon map (core.robot_model.RobotModel.tendons): the linear map from the bend
coordinates of every section to the length of every tendon, for

- per-section geometry: section k has its own eyelet radius d_k and its own tendons, T_k of
  them (3 or 4) at angles psi_kj about its axis (from its base x axis, as core.pcc's phi);
- routing: "per_section", each tendon anchored at its own section's base (a motor per section,
  as on the paper's modules), or "from_base", each tendon of section i running from its motor
  at the robot's base through the eyelets of every section below (at the same angle psi_ij and
  each section's own radius d_k; the frames are chained twist-free, core.pcc).

In bend coordinates q_k = (s_k, wx_k, wy_k), the part of a tendon at angle psi in section k is
    s_k - d_k (cos psi, sin psi) . w_k
(core.tendons, one section), so a tendon's length is a sum of such parts, linear in q:
    l = R q,  R (sum T_i x 3N),
block diagonal for "per_section" and block lower triangular for "from_base" (block (i, k) for
k <= i: the rows [1, -d_k cos psi_ij, -d_k sin psi_ij]). R is also the Jacobian dl/dq: the shape
Jacobian in tendon lengths is the one in bend coordinates times R's pseudo-inverse. With four
tendons R has more rows than columns: tendon motions in its left null space change no shape
(pretension), and bend_from_lengths is the least-squares inverse. shape_jacobian gives the
robot-shape Jacobian in these tendons' velocities.

Sections of fixed length (fixed_lengths_m: a NiTi or steel backbone) keep s_k = L_k: their
state is the bend w alone, a tendon's length is l = S L + A w - p (S, A: R's length and bend
columns; p: the pretension pull every tendon shares at rest, in the tendon motions that bend
nothing), and the inverse is the least-squares w = A^+ (l - S L), blind to the pretension: a
common pull of a section's tendons bends nothing (the slack-aware statics of such sections are
core.tendon_statics). The null space is then the tendon motions that bend nothing: the
pretension, which the laws hold at p (LawContext.taut).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from core.shape_jacobian import feature_point_jacobian_bend

ROUTINGS = ("per_section", "from_base")


def evenly_spaced_angles_rad(tendons: int) -> np.ndarray:
    """T angles from 90 degrees, evenly spaced (3: 90, 210, 330, as core.tendons)."""
    return np.deg2rad(90.0 + 360.0 * np.arange(tendons) / tendons)


@dataclass(frozen=True)
class TendonRouting:
    """radii_m: (N,) each section's eyelet radius; angles_rad: N arrays, section i's tendon
    angles (T_i,); routing: "per_section" or "from_base"."""

    radii_m: tuple
    angles_rad: tuple
    routing: str = "per_section"
    # (N,) each section's fixed length (m), or None: extensible sections (the paper's).
    fixed_lengths_m: tuple | None = None
    pretension_m: float = 0.0          # fixed lengths only: the pull every tendon shares at rest
    # Fixed lengths only, optional: (each section's bending stiffness over the first's (N,),
    # the tendons' k d_1^2 / K_1), what `identify` fits; the shape Jacobian is then the taut
    # statics' (response), not the stiff tendons' map.
    stiffness_ratios: tuple | None = None

    def __post_init__(self):
        if self.routing not in ROUTINGS:
            raise ValueError(f"routing: {self.routing!r} is not one of {', '.join(ROUTINGS)}")
        if len(self.radii_m) != len(self.angles_rad) or not self.radii_m:
            raise ValueError("one radius and one set of tendon angles a section")
        for k, angles in enumerate(self.angles_rad):
            if len(angles) < 3:
                raise ValueError(f"section {k + 1}: at least three tendons bend it every way")
        # Tuples of floats, so that two equal maps compare equal (numpy arrays would not).
        object.__setattr__(self, "radii_m", tuple(float(d) for d in self.radii_m))
        object.__setattr__(self, "angles_rad", tuple(tuple(float(a) for a in angles)
                                                     for angles in self.angles_rad))
        if self.fixed_lengths_m is not None:
            fixed = tuple(float(v) for v in self.fixed_lengths_m)
            if len(fixed) != len(self.radii_m) or min(fixed) <= 0:
                raise ValueError("fixed_lengths_m: one positive length a section")
            object.__setattr__(self, "fixed_lengths_m", fixed)
        elif self.pretension_m or self.stiffness_ratios is not None:
            raise ValueError("pretension_m, stiffness_ratios: for sections of fixed length only")
        if self.stiffness_ratios is not None:
            bending, tendon = self.stiffness_ratios
            bending = tuple(float(v) for v in bending)
            if len(bending) != len(self.radii_m) or min(bending) <= 0 or float(tendon) <= 0:
                raise ValueError("stiffness_ratios: a positive ratio a section, and the tendons'")
            object.__setattr__(self, "stiffness_ratios", (bending, float(tendon)))

    @classmethod
    def uniform(cls, sections: int, radius_m: float, tendons: int = 3,
                routing: str = "per_section", fixed_lengths_m=None,
                pretension_m: float = 0.0) -> TendonRouting:
        angles = tuple(evenly_spaced_angles_rad(tendons) for _ in range(sections))
        return cls(tuple([float(radius_m)] * sections), angles, routing,
                   None if fixed_lengths_m is None else tuple(fixed_lengths_m), pretension_m)

    @property
    def is_fixed_length(self) -> bool:
        return self.fixed_lengths_m is not None

    def bend_columns(self) -> np.ndarray:
        """The indices of R's bend columns (wx_k, wy_k of every section)."""
        return np.ravel([[3 * k + 1, 3 * k + 2] for k in range(self.sections)])

    def paths(self) -> TendonRouting:
        """The same tendons as paths alone: extensible, no pretension, no stiffness ratios
        (core.tendon_statics and core.identification take the lengths, the slack and the
        stiffnesses as their own)."""
        return TendonRouting(self.radii_m, self.angles_rad, self.routing)

    @cached_property
    def _rest(self) -> tuple[np.ndarray, np.ndarray]:
        """(q0 (3N,), l0 (J,)): fixed lengths only, the straight robot's bend coordinates and
        its tendons' lengths (S L - p: every path straight, less the shared pretension pull,
        projected on the motions that bend nothing); read-only."""
        q0 = np.zeros(3 * self.sections)
        q0[0::3] = self.fixed_lengths_m
        pull = self.null_space_basis @ (self.null_space_basis.T
                                        @ np.full(self._matrix.shape[0], self.pretension_m))
        l0 = self._matrix @ q0 - pull
        for a in (q0, l0):
            a.flags.writeable = False
        return q0, l0

    @property
    def sections(self) -> int:
        return len(self.radii_m)

    @property
    def tendons(self) -> list[int]:
        """T_i, the tendons of each section."""
        return [len(a) for a in self.angles_rad]

    @property
    def is_uniform(self) -> bool:
        """Every section has as many tendons: lengths then come as (N, T) arrays."""
        return len(set(self.tendons)) == 1

    @cached_property
    def _parts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rows (K, 3N), section (K,), tendon (K,)): every part of every tendon's path, the
        section it is in and the tendon (matrix()'s row) it belongs to; read-only."""
        n = self.sections
        rows, where, tendon = [], [], []
        paths = [(i, psi) for i, angles in enumerate(self.angles_rad) for psi in angles]
        for j, (i, psi) in enumerate(paths):
            first = 0 if self.routing == "from_base" else i
            for k in range(first, i + 1):
                row = np.zeros(3 * n)
                row[3 * k:3 * k + 3] = self.part_row(k, psi)
                rows.append(row)
                where.append(k)
                tendon.append(j)
        out = (np.array(rows), np.array(where, int), np.array(tendon, int))
        for a in out:
            a.flags.writeable = False
        return out

    @cached_property
    def _matrix(self) -> np.ndarray:
        rows, _, tendon = self._parts
        out = np.zeros((sum(self.tendons), rows.shape[1]))
        np.add.at(out, tendon, rows)        # a tendon's length is the sum of its parts
        out.flags.writeable = False
        return out

    def part_row(self, section: int, psi_rad: float) -> np.ndarray:
        """(3,) the part in section `section` of a tendon at angle psi: its length is this
        row times the section's bend coordinates (core.tendons)."""
        d = self.radii_m[section]
        return np.array([1.0, -d * np.cos(psi_rad), -d * np.sin(psi_rad)])

    def matrix(self) -> np.ndarray:
        """R (sum T_i, 3N): tendon lengths = R @ q.ravel(), q (N, 3) bend coordinates; the rows
        section by section, each section's tendons in the order of its angles. Read-only."""
        return self._matrix

    @cached_property
    def pinv(self) -> np.ndarray:
        """R^+ (3N, sum T_i): tendon lengths or velocities -> bend coordinates (least squares,
        blind to the pretension); with fixed lengths, its length rows are 0 (a tendon motion
        changes the bend only). Read-only."""
        if self.is_fixed_length:
            out = np.zeros(self._matrix.shape[::-1])
            bend = self.bend_columns()
            out[bend] = np.linalg.pinv(self._matrix[:, bend])
        else:
            out = np.linalg.pinv(self._matrix)
        out.flags.writeable = False
        return out

    @cached_property
    def response(self) -> np.ndarray:
        """(3N, sum T_i): tendon velocities -> bend velocities as the robot answers them: the
        pseudo-inverse, or with stiffness_ratios the statics of taut tendons that stretch
        (core.tendon_statics: K w + k A^T (A w - b) = 0, so dw/dl = (K / k + A^T A)^-1 A^T,
        K / k = each section's ratio x d_1^2 / (k d_1^2 / K_1)): a bend short of the stiff
        map's by the stretch. Its null space is the pinv's (a common pull bends nothing).
        Read-only."""
        if self.stiffness_ratios is None:
            return self.pinv
        bending, tendon = self.stiffness_ratios
        bend = self.bend_columns()
        a = self._matrix[:, bend]
        soft = np.repeat(bending, 2) * self.radii_m[0] ** 2 / tendon
        out = np.zeros(self._matrix.shape[::-1])
        out[bend] = np.linalg.solve(np.diag(soft) + a.T @ a, a.T)
        out.flags.writeable = False
        return out

    def lengths(self, q) -> np.ndarray:
        """Every tendon's length (..., sum T_i) m of shapes q (..., N, 3) (with fixed lengths,
        q's own lengths are the sections' whatever they say)."""
        q = np.asarray(q, float)
        flat = q.reshape(*q.shape[:-2], -1)
        if not self.is_fixed_length:
            return flat @ self._matrix.T
        bend = self.bend_columns()
        return self._rest[1] + flat[..., bend] @ self._matrix[:, bend].T

    def bend_from_lengths(self, lengths_m) -> np.ndarray:
        """The shapes q (..., N, 3) whose tendons are closest to lengths_m (..., sum T_i), or
        (..., N, T) (least squares: exact for lengths a shape has, whatever their pretension)."""
        lengths = np.asarray(lengths_m, float)
        total = sum(self.tendons)
        # (..., N, T), one row a section, whenever it has that shape (a one-section robot's
        # (1, T) too), else (..., sum T_i).
        if self.is_uniform and lengths.shape[-2:] == (self.sections, self.tendons[0]):
            lengths = lengths.reshape(*lengths.shape[:-2], total)
        if self.is_fixed_length:
            q0, l0 = self._rest
            return ((lengths - l0) @ self.pinv.T + q0).reshape(*lengths.shape[:-1],
                                                               self.sections, 3)
        return (lengths @ self.pinv.T).reshape(*lengths.shape[:-1], self.sections, 3)

    def parts(self) -> tuple[np.ndarray, np.ndarray]:
        """(P (K, 3N), sections (K,)): every tendon's part in every section it passes through,
        as rows in the bend coordinates, and the section each part is in (read-only). A
        section's length range bounds every part in it (the section is the length of its own
        tendons). Routed per section, the parts are matrix()'s rows in its order."""
        rows, where, _ = self._parts
        return rows, where

    def path_sections(self) -> list[np.ndarray]:
        """For each tendon (in matrix()'s order), the sections its path runs through."""
        _, where, tendon = self._parts
        return [where[tendon == j] for j in range(sum(self.tendons))]

    def scaled(self, factor: float) -> TendonRouting:
        """The same map with every eyelet radius times factor (a calibration's effective
        radius)."""
        return TendonRouting(tuple(d * factor for d in self.radii_m), self.angles_rad,
                             self.routing, self.fixed_lengths_m, self.pretension_m,
                             self.stiffness_ratios)

    def null_space(self) -> np.ndarray:
        """(sum T_i, K) an orthonormal basis of the tendon motions that change no shape (K = 0
        with three tendons a section; with fixed lengths, the pretension too: K >= N)."""
        return self.null_space_basis.copy()

    @cached_property
    def null_space_basis(self) -> np.ndarray:
        """null_space(), computed once; read-only."""
        m = self._matrix[:, self.bend_columns()] if self.is_fixed_length else self._matrix
        u, sv, _ = np.linalg.svd(m, full_matrices=True)
        rank = int(np.sum(sv > sv[0] * 1e-12))
        out = u[:, rank:]
        out.flags.writeable = False
        return out

    def shape_jacobian(self, lengths_m, marker_offset_m=(0.0, 0.0, 0.0)) -> np.ndarray:
        """J_shape (3N, sum T_i): tendon velocities (m/s, in the order of matrix()'s rows) ->
        feature point velocities (m/s, base frame), at the shape these lengths hold: the
        Jacobian in bend coordinates (core.shape_jacobian) times R's pseudo-inverse, which is
        blind to the pretension (a null-space motion moves no feature point); with
        stiffness_ratios, times the taut statics' response. For three
        tendons a section anchored per section it is core.shape_jacobian.shape_jacobian."""
        q = self.bend_from_lengths(lengths_m)
        return feature_point_jacobian_bend(q, marker_offset_m) @ self.response

    def rest_null_m(self) -> np.ndarray:
        """(K,) where the laws hold the lengths' part in the null space: 0 for extensible
        sections (four tendons: no pretension), the straight robot's, less the pretension pull,
        for fixed lengths."""
        if not self.is_fixed_length:
            return np.zeros(self.null_space_basis.shape[1])
        return self.null_space_basis.T @ self._rest[1]

    def section_of_tendon(self) -> np.ndarray:
        """(sum T_i,) the section each tendon belongs to (0-based)."""
        return np.repeat(np.arange(self.sections), self.tendons)
