"""What the controller and the reference-shape solver know about the robot and the camera that
sees it: the *model* (each section's geometry, its tendons and how they are routed, the
calibrated camera pose, the camera's intrinsics). The simulated world is built from the same
configuration but deliberately differs from it.

Tendon lengths come as (N, T) arrays, T tendons a section (every section has as many), in the
order of core.tendon_routing: with routing "from_base" a length is the motor's, the sum of the
tendon's parts in every section it runs through."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.camera_model import Intrinsics, features_from_points, project, transform_points
from core.markers import MarkerLayout
from core.pcc import chain_transforms, feature_points, tip_positions
from core.reach import Reach
from core.rotations import invert_transform
from core.servo.limits import TendonLimits
from core.tendon_routing import TendonRouting, evenly_spaced_angles_rad

# A marker turned further than this from the camera is not found reliably (the simulated 30 mm
# marker at 0.95 m is lost near 52 deg; a nearer one, larger in the image, holds a little longer).
MAX_MARKER_TILT_DEG = 55.0

def per_section(value, sections: int, name: str) -> np.ndarray:
    """(N,) floats of a value given for every section (a number) or one a section: a copy of
    its own, read-only."""
    out = np.array(value, float)
    if out.ndim == 0:
        out = np.full(sections, out)
    if out.shape != (sections,):
        raise ValueError(f"{name}: one value, or one a section ({sections}), not {out.shape}")
    out.flags.writeable = False
    return out


@dataclass(frozen=True)
class RobotModel:
    """Per-section values are given as one number for every section or one a section; they
    are kept as (N,) arrays (marker_offset_m as (N, 3))."""

    sections: int
    tendon_radius_m: np.ndarray      # (N,) each section's eyelet radius (m)
    length_min_m: np.ndarray         # (N,) each section's length range (m)
    length_max_m: np.ndarray
    marker_offset_m: np.ndarray      # (N, 3) marker centre in each tip frame (m)
    intrinsics: Intrinsics
    cam_T_base: np.ndarray           # 4x4: base coordinates -> camera coordinates
    body_radius_m: np.ndarray = 0.025   # (N,)
    max_tendon_speed_mps: float = 0.02
    reach: Reach | None = None       # the length-bending coupling; None: the PCC box only
    # More markers per tip: (section 0-based, offset (3,), normal (3,)) in the tip frame, ids
    # sections, sections + 1, ... in this order (core.markers).
    extra_markers: tuple = ()
    # Each section's tendon angles (deg, from its base x axis); None: three a section at 90,
    # 210 and 330 (the paper's). Every section has as many tendons.
    tendon_angles_deg: tuple | None = None
    routing: str = "per_section"     # core.tendon_routing.ROUTINGS
    # (N,) each section's fixed length (m): a NiTi or steel backbone (core.tendon_routing),
    # whose length range (length_min_m..length_max_m) is then that of its tendons' parts as it
    # bends; None: extensible sections. pretension_m: the pull its tendons share at rest.
    fixed_lengths_m: tuple | None = None
    pretension_m: float = 0.0
    stiffness_ratios: tuple | None = None    # fixed lengths: core.tendon_routing's
    base_T_cam: np.ndarray = field(init=False, repr=False)   # 4x4: camera -> base
    tendons: TendonRouting = field(init=False, repr=False)  # the tendon map

    def __post_init__(self):
        n = self.sections
        for name in ("tendon_radius_m", "length_min_m", "length_max_m", "body_radius_m"):
            object.__setattr__(self, name, per_section(getattr(self, name), n, name))
        offsets = np.broadcast_to(np.asarray(self.marker_offset_m, float), (n, 3)).copy()
        offsets.flags.writeable = False
        object.__setattr__(self, "marker_offset_m", offsets)
        object.__setattr__(self, "base_T_cam", invert_transform(self.cam_T_base))
        angles = (tuple(evenly_spaced_angles_rad(3) for _ in range(n))
                  if self.tendon_angles_deg is None
                  else tuple(np.deg2rad(a) for a in self.tendon_angles_deg))
        routing = TendonRouting(tuple(self.tendon_radius_m), angles, self.routing,
                                self.fixed_lengths_m, self.pretension_m, self.stiffness_ratios)
        if not routing.is_uniform:
            raise ValueError("every section needs as many tendons (lengths are (N, T) arrays)")
        if self.reach is not None and routing != TendonRouting(
                routing.radii_m, tuple(evenly_spaced_angles_rad(3) for _ in range(n))):
            # (a section of fixed length is not the reach model's either: its routing differs)
            raise ValueError("the reach model (core.reach) holds for three tendons a section at "
                             "90, 210 and 330 deg, routed per section")
        object.__setattr__(self, "tendons", routing)

    @property
    def cam_R_base(self) -> np.ndarray:
        return self.cam_T_base[:3, :3]

    @property
    def tendons_per_section(self) -> int:
        return self.tendons.tendons[0]

    @property
    def lengths_shape(self) -> tuple[int, int]:
        """(N, T): the shape of every tendon-length array."""
        return self.sections, self.tendons_per_section

    def bend_from_lengths(self, lengths_m) -> np.ndarray:
        """Tendon lengths (..., N, T) -> the shape's bend coordinates (..., N, 3) (least
        squares: with four tendons, whatever their pretension)."""
        return self.tendons.bend_from_lengths(lengths_m)

    def lengths_from_bend(self, bend) -> np.ndarray:
        """Bend coordinates (..., N, 3) -> every tendon's length (..., N, T)."""
        lengths = self.tendons.lengths(bend)
        return lengths.reshape(*lengths.shape[:-1], *self.lengths_shape)

    def shape_jacobian(self, lengths_m, marker_offset_m=None) -> np.ndarray:
        """J_shape (3N, N T): tendon velocities -> feature point velocities (base frame) at the
        shape the lengths (N, T) hold; marker_offset_m (3,) or (N, 3), default the model's."""
        offsets = self.marker_offset_m if marker_offset_m is None else marker_offset_m
        return self.tendons.shape_jacobian(lengths_m, offsets)

    def stops_m(self) -> tuple[np.ndarray, np.ndarray]:
        """(low, high), each (N, T): a tendon's length stops, the sums of the length ranges of
        the sections its path runs through (its own section's range when routed per section)."""
        paths = self.tendons.path_sections()
        low = np.array([self.length_min_m[p].sum() for p in paths]).reshape(self.lengths_shape)
        high = np.array([self.length_max_m[p].sum() for p in paths]).reshape(self.lengths_shape)
        return low, high

    @property
    def limits(self) -> TendonLimits:
        low, high = self.stops_m()
        return TendonLimits(low, high, self.max_tendon_speed_mps)

    def straight_bend(self, section_lengths_m) -> np.ndarray:
        """(N, 3) every section straight, at section_lengths_m (one number, or (N,)); sections
        of fixed length at their own."""
        q = np.zeros((self.sections, 3))
        q[:, 0] = section_lengths_m if self.fixed_lengths_m is None else self.fixed_lengths_m
        return q

    def straight_lengths(self, section_lengths_m) -> np.ndarray:
        """(N, T) the tendon lengths of the straight robot at section_lengths_m (routed from
        the base, a tendon is as long as the sections it runs through)."""
        return self.lengths_from_bend(self.straight_bend(section_lengths_m))

    def retracted_bend(self) -> np.ndarray:
        """(N, 3) every section straight at its shortest."""
        return self.straight_bend(self.length_min_m)

    def retracted_lengths(self) -> np.ndarray:
        return self.straight_lengths(self.length_min_m)

    def part_problems(self, bend, tolerance_m: float = 1e-9) -> list[str]:
        """Why the tendons could not take the shape bend (N, 3): one sentence per section where
        a tendon's part is outside the section's length range (a section is as long as the
        tendons in it: with tendons routed from the base, its own and every distal one)."""
        rows, where = self.tendons.parts()
        parts = rows @ np.asarray(bend, float).ravel()
        lo, hi = self.length_min_m[where], self.length_max_m[where]
        out = []
        for k in range(self.sections):
            mine = where == k
            bad = mine & ((parts < lo - tolerance_m) | (parts > hi + tolerance_m))
            if np.any(bad):
                out.append(f"section {k + 1}: its tendons would be {parts[mine].min() * 1e3:.1f}-"
                           f"{parts[mine].max() * 1e3:.1f} mm long in it, outside its length "
                           f"range [{lo[mine][0] * 1e3:.1f}, {hi[mine][0] * 1e3:.1f}] mm")
        return out

    # -- predictions by the model (used for reference features and overlays)

    def feature_points_camera(self, lengths_m) -> np.ndarray:
        """Marker points (N, 3) in the camera frame for tendon lengths (N, T), by the model."""
        qs = self.bend_from_lengths(lengths_m)
        return transform_points(self.cam_T_base, feature_points(qs, self.marker_offset_m))

    def features_of_lengths(self, lengths_m) -> np.ndarray:
        """Predicted features [u, v, log Z] (N, 3) of a shape given by tendon lengths."""
        return features_from_points(self.feature_points_camera(lengths_m), self.intrinsics)

    def tips_camera(self, lengths_m) -> np.ndarray:
        """Backbone tip points (N, 3) in the camera frame, by the model."""
        qs = self.bend_from_lengths(lengths_m)
        return transform_points(self.cam_T_base, tip_positions(qs))

    @property
    def markers(self) -> MarkerLayout:
        """Every marker: the sections' own (ids 0..N-1), then the extra ones."""
        return MarkerLayout.of(self.sections, self.marker_offset_m, self.extra_markers)

    def marker_view(self, bend, layout: MarkerLayout | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
        """Marker centres (M, 3) in the camera frame at the shape bend (N, 3), and the angle
        (M,) in rad between each marker's normal and the direction to the camera; M markers of
        the layout (default: each section's own marker only)."""
        layout = layout or MarkerLayout.of(self.sections, self.marker_offset_m)
        poses = self.cam_T_base @ chain_transforms(np.atleast_2d(np.asarray(bend, float)))
        rot = poses[layout.sections, :3, :3]
        centres = poses[layout.sections, :3, 3] + np.einsum("mij,mj->mi", rot, layout.offsets)
        normals = np.einsum("mij,mj->mi", rot, layout.normals)
        to_cam = -centres / np.linalg.norm(centres, axis=1, keepdims=True)
        return centres, np.arccos(np.clip(np.sum(normals * to_cam, axis=1), -1.0, 1.0))

    def marker_view_problems(self, bend, max_tilt_deg: float = MAX_MARKER_TILT_DEG) -> list[str]:
        """Why the camera would not see some markers at the shape bend (N, 3): one sentence per
        section whose marker is behind the camera or outside the image, or faces more than
        max_tilt_deg away from it (ArUco stops finding a marker seen that edge-on). Empty when
        every marker is in view."""
        layout = self.markers
        centres, tilts = self.marker_view(bend, layout)
        out = []
        for k in range(self.sections):
            why = []
            for m in np.flatnonzero(layout.sections == k):
                c, tilt = centres[m], float(np.degrees(tilts[m]))
                if c[2] <= 0:
                    why.append((m, "be behind the camera"))
                elif not self.intrinsics.contains(project(c, self.intrinsics)):
                    why.append((m, "be outside the camera image"))
                elif tilt > max_tilt_deg:
                    why.append((m, f"face {tilt:.1f} deg away from the camera (more than "
                                   f"{max_tilt_deg:g}: it would not be seen)"))
                else:
                    why = []
                    break          # one marker of the section in view is enough
            if len(why) == 1:
                out.append(f"the marker of section {k + 1} would {why[0][1]}")
            elif why:
                out.append(f"no marker of section {k + 1} would be seen: " + "; ".join(
                    f"marker {m} would {reason}" for m, reason in why))
        return out

    def shape_problems(self, lengths_m) -> list[str]:
        """Why a shape given as tendon lengths (N, T) would not work as a reference: markers
        the camera would not see (marker_view_problems), tendon parts outside a section's
        length range (part_problems), sections whose tendons could not hold it (core.reach).
        Empty when it is fine."""
        lengths = np.atleast_2d(np.asarray(lengths_m, float))
        bend = self.bend_from_lengths(lengths)
        problems = self.marker_view_problems(bend)
        if self.routing != "per_section":     # per section, the lengths are the parts
            problems += self.part_problems(bend)
        if self.reach is not None:
            problems += self.reach.problems(lengths, self.tendon_radius_m)
        return problems
