"""What the controller and the reference-shape solver know about the robot and the camera that
sees it: the *model* (nominal tendon radius, the calibrated camera pose, the camera's
intrinsics). The simulated world is built from the same configuration but deliberately differs
from it."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.camera_model import Intrinsics, features_from_points, project, transform_points
from core.markers import MarkerLayout
from core.pcc import chain_transforms, feature_points, tip_positions
from core.reach import Reach
from core.rotations import invert_transform
from core.servo.limits import TendonLimits
from core.tendons import bend_from_lengths

# A marker turned further than this from the camera is not found reliably (the simulated 30 mm
# marker at 0.95 m is lost near 52 deg; a nearer one, larger in the image, holds a little longer).
MAX_MARKER_TILT_DEG = 55.0

@dataclass(frozen=True)
class RobotModel:
    sections: int
    tendon_radius_m: float
    length_min_m: float
    length_max_m: float
    marker_offset_m: np.ndarray      # (3,) marker centre in each tip frame (m)
    intrinsics: Intrinsics
    cam_T_base: np.ndarray           # 4x4: base coordinates -> camera coordinates
    body_radius_m: float = 0.025
    max_tendon_speed_mps: float = 0.02
    reach: Reach | None = None       # the length-bending coupling; None: the PCC box only
    # More markers per tip: (section 0-based, offset (3,), normal (3,)) in the tip frame, ids
    # sections, sections + 1, ... in this order (core.markers).
    extra_markers: tuple = ()
    base_T_cam: np.ndarray = field(init=False, repr=False)   # 4x4: camera -> base

    def __post_init__(self):
        object.__setattr__(self, "marker_offset_m", np.asarray(self.marker_offset_m, float))
        object.__setattr__(self, "base_T_cam", invert_transform(self.cam_T_base))

    @property
    def cam_R_base(self) -> np.ndarray:
        return self.cam_T_base[:3, :3]

    @property
    def limits(self) -> TendonLimits:
        return TendonLimits(self.length_min_m, self.length_max_m, self.max_tendon_speed_mps)

    def retracted_lengths(self) -> np.ndarray:
        return np.full((self.sections, 3), self.length_min_m)

    # -- predictions by the model (used for reference features and overlays)

    def feature_points_camera(self, lengths_m) -> np.ndarray:
        """Marker points (N, 3) in the camera frame for tendon lengths (N, 3), by the model."""
        qs = bend_from_lengths(np.asarray(lengths_m, float), self.tendon_radius_m)
        return transform_points(self.cam_T_base, feature_points(qs, self.marker_offset_m))

    def features_of_lengths(self, lengths_m) -> np.ndarray:
        """Predicted features [u, v, log Z] (N, 3) of a shape given by tendon lengths."""
        return features_from_points(self.feature_points_camera(lengths_m), self.intrinsics)

    def tips_camera(self, lengths_m) -> np.ndarray:
        """Backbone tip points (N, 3) in the camera frame, by the model."""
        qs = bend_from_lengths(np.asarray(lengths_m, float), self.tendon_radius_m)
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
        """Why a shape given as tendon lengths (N, 3) would not work as a reference: markers
        the camera would not see (marker_view_problems), sections whose tendons could not hold
        it (core.reach). Empty when it is fine."""
        lengths = np.atleast_2d(np.asarray(lengths_m, float))
        problems = self.marker_view_problems(bend_from_lengths(lengths, self.tendon_radius_m))
        if self.reach is not None:
            problems += self.reach.problems(lengths, self.tendon_radius_m)
        return problems
