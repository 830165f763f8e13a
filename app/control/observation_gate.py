"""The loop's plausibility gates (core.observation_gates) and what they remember between cycles:
every observed point's last accepted position and time (the jump gate's), the marker speed
bound the last servo step found, and the counts of what they rejected. One entry per marker
(markers tracked) or per section (markerless tracking: each section tip's fitted point)."""

from __future__ import annotations

import numpy as np

from core.camera_model import points_from_features
from core.observation_gates import REASONS, gate_observation, max_marker_speed_mps, speed_bound_mps
from core.robot_model import RobotModel


class ObservationGate:
    def __init__(self, model: RobotModel, count: int, depth_range_m: tuple[float, float],
                 jump_margin_m: float):
        self.model = model
        self.depth_range_m = depth_range_m
        self.jump_margin_m = jump_margin_m
        self.rejections = dict.fromkeys(REASONS, 0)    # reason -> points rejected so far
        self.rejected: tuple = (None,) * count          # why each was rejected last cycle
        self._points = np.full((count, 3), np.nan)      # last accepted points (camera)
        self._time = np.full(count, -np.inf)
        layout = model.markers
        # The jump gate's speed bound, for the marker furthest from its tip.
        self._offset = layout.offsets[np.argmax(np.linalg.norm(layout.offsets, axis=1))]
        self._speed_bound: tuple | None = None     # (lengths, marker speed bound) J_shape gave

    def note_step(self, lengths_m, sigma_max: float) -> None:
        """The servo step's largest singular value of J_shape at these lengths: the next
        cycle's jump gate needs it at this shape."""
        if np.isfinite(sigma_max):
            self._speed_bound = (np.array(lengths_m, copy=True), speed_bound_mps(
                sigma_max, np.size(lengths_m), self.model.max_tendon_speed_mps))

    def apply(self, obs, frame_time_s: float, bend, servoing: bool):
        """The observation with what the gates reject made not seen, counted. The jump gate acts
        only while servoing, so that tracking starts from wherever the robot is."""
        m = self.model
        previous, step = None, None
        if servoing:
            lengths = m.lengths_from_bend(bend)
            if self._speed_bound is not None and np.array_equal(self._speed_bound[0], lengths):
                speed = self._speed_bound[1]      # the servo step of last cycle had it
            else:
                speed = max_marker_speed_mps(m.shape_jacobian(lengths, self._offset),
                                             m.max_tendon_speed_mps)
            elapsed = np.clip(frame_time_s - self._time, 0.0, 10.0)
            previous, step = self._points, speed * elapsed + self.jump_margin_m
        gated, reasons = gate_observation(obs, m.intrinsics, depth_range_m=self.depth_range_m,
                                          previous_points_m=previous, max_step_m=step)
        for reason in reasons:
            if reason is not None:
                self.rejections[reason] += 1
        self.rejected = tuple(reasons)
        seen = gated.visible
        if np.any(seen):
            self._points[seen] = points_from_features(gated.features[seen], m.intrinsics)
            self._time[seen] = frame_time_s
        return gated

    def lost_what(self, lost, markerless_why=None) -> str:
        """'marker 1, 2 rejected (jump)', or with markerless tracking (markerless_why: what it
        told of each section) 'section 2 (has 12 depth points ...)'."""
        why = self.rejected
        if markerless_why is not None:
            told = [w or t or "not trusted" for w, t in zip(why, markerless_why, strict=True)]
            return "section " + ", ".join(f"{i + 1} ({told[i]})" for i in np.flatnonzero(lost))
        return "marker " + ", ".join(str(i) + (f" rejected ({why[i]})" if why[i] else "")
                                     for i in np.flatnonzero(lost))
