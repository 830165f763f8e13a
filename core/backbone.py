"""A robot's shape as any plant knows it: points along the backbone and the pose of every section
tip. The renderer draws this, so a PCC plant and a Cosserat rod go through the same images.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.pcc import frames_along_backbone


@dataclass(frozen=True)
class Backbone:
    """points_m (M, 3): the backbone in the base frame, base first, consecutive points close
    together; tip_poses (N, 4, 4): base_T_tip of every section (the markers sit on these)."""

    points_m: np.ndarray
    tip_poses: np.ndarray

    def arc_length_m(self) -> np.ndarray:
        """(M,) distance along the backbone from the base to every point."""
        steps = np.linalg.norm(np.diff(self.points_m, axis=0), axis=1)
        return np.concatenate([[0.0], np.cumsum(steps)])

    def resampled(self, spacing_m: float) -> Backbone:
        """The same curve with points no more than spacing_m apart (linear between the given
        points), or itself if they already are."""
        arc = self.arc_length_m()
        if len(arc) < 2 or np.max(np.diff(arc)) <= spacing_m:
            return self
        count = max(2, int(np.ceil(arc[-1] / spacing_m)) + 1)
        at = np.linspace(0.0, arc[-1], count)
        points = np.stack([np.interp(at, arc, self.points_m[:, i]) for i in range(3)], axis=1)
        return Backbone(points, self.tip_poses)


def pcc_backbone(bend: np.ndarray, spacing_m: float) -> Backbone:
    """The backbone of PCC arcs, bend coordinates (N, 3), sampled no coarser than spacing_m
    (and at least 4 samples per section)."""
    q = np.atleast_2d(np.asarray(bend, float))
    samples = max(4, int(np.ceil(np.max(q[:, 0]) / spacing_m)))
    frames = frames_along_backbone(q, samples)
    return Backbone(frames[:, :3, 3], frames[samples::samples])
