"""Markerless tracking in the loop (issue 22, `[camera] tracking = "markerless"`): each frame's
arcs fitted to the body's depth points (core.markerless_tracker), given as the observation the
marker path gives (each section tip's features, seen or not) so that the gates, the servo law,
the stall watch and the lost-marker handling run unchanged. A section the fit does not trust is
a marker not seen: held for the cycle, a fault after [app] marker_loss_timeout_s.

Hybrid: the tip markers are still looked for (2-3 ms a 1280x720 frame); a marker seen anchors
its section's tip in the fit and its pixels are left out of the body's, so that a robot with
markers keeps a section whose marker is lost, and one without them loses nothing by it."""

from __future__ import annotations

import time

import numpy as np

from core.markerless_fit import MarkerlessSettings
from core.markerless_tracker import MarkerlessTracker, TrustSettings
from core.perception import Observation
from core.robot_model import RobotModel
from core.state_estimation import ShapeEstimate
from drivers.interfaces import Frame


class MarkerlessObserver:
    def __init__(self, model: RobotModel, settings: MarkerlessSettings | None = None,
                 trust: TrustSettings | None = None):
        self.model = model
        self.tracker = MarkerlessTracker(model, settings, trust or TrustSettings())
        n = model.sections
        self.why: tuple = (None,) * n          # why each section was not trusted last frame
        self._fitted = model.retracted_bend()

    @classmethod
    def for_loop(cls, model: RobotModel, settings) -> MarkerlessObserver | None:
        """The observer a loop with these settings (app.control.cycle_record.LoopSettings)
        uses: None unless it tracks markerless."""
        if not settings.markerless:
            return None
        return cls(model, settings.markerless_fit, settings.markerless_trust)

    def observe(self, frame: Frame, prior_lengths_m, timings: dict, markers=None
                ) -> Observation:
        """The sections' features (N, 3) from the frame's depth, given the tendon lengths
        (N, T) the actuator reports and the markers seen (hybrid: core.markerless_tracker's
        `markers`, or None); timings["detect"] gets the time it took, in ms."""
        t0 = time.perf_counter()
        fit = self.tracker.observe(frame.depth_raw, frame.depth_scale_m, prior_lengths_m,
                                   markers)
        timings["detect"] = (time.perf_counter() - t0) * 1e3
        self.why, self._fitted = fit.why, fit.bend
        n = self.model.sections
        corners = np.full((n, 4, 2), np.nan) if markers is None else markers[2][:n]
        return Observation(fit.features.copy(), fit.trusted.copy(), corners, np.zeros(n, bool))

    def estimate(self, obs: Observation, previous_bend) -> ShapeEstimate:
        """The fitted arcs of the sections still seen after the gates; the others keep theirs."""
        seen = obs.visible
        bend = np.where(seen[:, None], self._fitted, previous_bend)
        return ShapeEstimate(bend, self.model.lengths_from_bend(bend), ~seen,
                             np.zeros(self.model.sections))
