"""Several markers per tip, in the loop: which marker each section is read from this frame (its
own when seen, else an extra one on its tip: core.markers.MarkerLayout.choose), which markers to
track in windows, and the sections' own features for the servo law."""

from __future__ import annotations

import dataclasses

import numpy as np

from core.robot_model import RobotModel


class MarkerChoice:
    def __init__(self, model: RobotModel):
        self.model = model
        self.layout = model.markers               # every marker: the sections' own, extras
        self.choice: np.ndarray | None = None     # (N,) marker each section was read from

    def wanted(self) -> np.ndarray | None:
        """The markers to track in windows this frame: the one each section is read from (all of
        a section's when it has none). A spare out of view would otherwise make every frame a
        full search; the spares are found in the full searches, a section read from an extra
        marker goes back to its own at the next one (every [camera] full_frame_every frames)."""
        if self.choice is None or self.layout.count == self.model.sections:
            return None
        in_use = self.choice[self.layout.sections]
        return (in_use < 0) | (in_use == np.arange(self.layout.count))

    def per_section(self, obs):
        """The markers' observation (M) as one per section (N): each section read from its own
        marker if seen, else from an extra one on its tip (MarkerLayout.choose); and the offset
        (N, 3) of the marker each was read from."""
        layout, n = self.layout, self.model.sections
        if layout.count == n:
            return obs, self.model.marker_offset_m
        choice = layout.choose(obs.visible, n, self.choice)
        self.choice = choice
        seen = choice >= 0
        pick = np.where(seen, choice, np.arange(n))
        features = np.where(seen[:, None], obs.features[pick], np.nan)
        offsets = layout.offsets[pick]
        duplicated = None if obs.duplicated is None else obs.duplicated[:n]
        return dataclasses.replace(obs, features=features, visible=seen,
                                   corners=obs.corners[:n], depth_missing=obs.depth_missing[:n],
                                   duplicated=duplicated), offsets

    def as_own(self, obs, est):
        """Sections read from an extra marker get the features their own marker has at the
        estimated shape: the reference and the servo law are in the sections' own markers, and
        the estimate (an exact fit of the marker that was seen) carries the change."""
        if self.choice is None:
            return obs
        n = self.model.sections
        other = (self.choice >= 0) & (self.choice != np.arange(n))
        if not np.any(other):
            return obs
        own = self.model.features_of_lengths(est.lengths_m)
        return dataclasses.replace(obs, features=np.where(other[:, None], own, obs.features))
