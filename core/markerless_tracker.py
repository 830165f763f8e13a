"""Markerless tracking, frame after frame (issue 22): the arcs fitted to the body's depth points
(core.markerless_fit), warm-started from the last estimate moved by the commanded motion, with
the motors' tendon lengths as the prior; the features the servo law needs (each section's marker
point's pixel and log depth) from the fitted arcs; and a confidence a section, so that the loop
treats a section it cannot trust as it treats a lost marker.

A section is trusted when enough points fall on it (points whose closest backbone point is on
it), when they are spread along it (the fraction of its backbone segments that points fall on:
a section half out of the image or behind a cable has its tip from the prior alone), when their
median distance to the fitted surface is small (a fit on the wrong side of a bend, or stuck on
a cable, leaves the points centimetres from it), and when its marker point is in the image.
Stateful, one per camera stream; not thread-safe (the control loop's thread owns it).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from core.camera_model import features_from_points, points_from_features, project, transform_points
from core.markerless_fit import MarkerlessSettings, body_points, fit_arcs
from core.pcc import feature_points, section_transform
from core.robot_model import RobotModel
from core.rotations import invert_transform
from core.state_estimation import bend_from_feature_point
from core.tube_fit import surface_distances


@dataclass(frozen=True)
class TrustSettings:
    min_points: int = 40            # points on a section
    min_coverage: float = 0.4       # of its backbone segments with a point on them
    max_median_m: float = 0.003     # the points' median |distance| to the fitted surface
    # The fitted section's length against the motors' (which know it to a millimetre or two):
    # a section stretched along the next one's points (a fit from a shape on the wrong side of
    # a bend) covers them and fits them well, and is found out by its length alone.
    max_length_error_m: float = 0.01
    # A section whose marker was seen (hybrid) is trusted on it, however little of its body
    # the camera sees, if the fitted arcs put the marker this close to where it was seen.
    max_anchor_gap_m: float = 0.005


@dataclass(frozen=True)
class MarkerlessObservation:
    bend: np.ndarray                # (N, 3) fitted arcs (a section not trusted: the fit anyway)
    features: np.ndarray            # (N, 3) [u, v, log Z] of each section's marker point; NaN
    trusted: np.ndarray             # (N,) bool      where not trusted
    points: np.ndarray              # (N,) body points on each section
    coverage: np.ndarray            # (N,) fraction of its backbone segments points fall on
    median_m: np.ndarray            # (N,) the points' median |distance| to the fitted surface
    why: tuple                      # (N,) why a section is not trusted, or None

    def summary(self) -> str:
        """Why the sections not trusted are not, one clause each ('' when all are)."""
        return "; ".join(f"section {k + 1} {w}" for k, w in enumerate(self.why) if w)


def anchored_start(start, anchors, offsets) -> np.ndarray:
    """start (N, 3) with each anchored section's arc put through its marker (the closed form of
    core.state_estimation, base first, each in the frame of the arcs below it): the fit then
    starts where the strong anchor terms already hold, and takes fewer steps."""
    out = np.array(start, float, copy=True)
    base = np.eye(4)
    for k in range(len(out)):
        if np.all(np.isfinite(anchors[k])):
            local = transform_points(invert_transform(base), anchors[k])
            q, _ = bend_from_feature_point(local, offsets[k])
            if np.all(np.isfinite(q)):
                out[k] = q
        base = base @ section_transform(out[k])
    return out


class MarkerlessTracker:
    def __init__(self, model: RobotModel, settings: MarkerlessSettings | None = None,
                 trust: TrustSettings = TrustSettings(), seed: int = 0):
        self.model = model
        self.settings = settings or MarkerlessSettings()
        self.trust = trust
        self._rng = np.random.default_rng(seed)
        self._last: np.ndarray | None = None        # (N, 3) last estimate
        self._last_prior: np.ndarray | None = None  # (N, 3) the motors' shape then
        self._markers: tuple | None = None          # this frame's (anchors, offsets, quads)
        self._quads: np.ndarray | None = None       # (M, 4, 2) each marker's last quad found
        self._quad_at: np.ndarray | None = None     # (M, 2) its predicted pixel then

    def reset(self) -> None:
        """Forget the last estimate: the next frame starts from the motors' shape."""
        self._last = self._last_prior = None

    def observe(self, depth_raw: np.ndarray, depth_scale_m: float, prior_lengths_m,
                markers=None) -> MarkerlessObservation:
        """The arcs and features of one aligned depth frame (H, W) in sensor units, given the
        tendon lengths (N, T) the actuator reports. Never raises on what a frame holds: a frame
        with no body points near the prediction gives no section trusted.
        markers (hybrid): (features (N, 3) [u, v, log Z] of the marker each section was seen
        by, NaN rows where none; their offsets (N, 3) in the tip frames; every found marker's
        quad (M, 4, 2), NaN where not found), or None."""
        m = self.model
        prior = m.bend_from_lengths(np.asarray(prior_lengths_m, float))
        if not np.all(np.isfinite(prior)):
            return self._untrusted(m.retracted_bend(), "has no motor lengths to fit from")
        if self._last is None:
            start = prior
        else:
            # The last estimate moved as the motors moved since.
            start = self._last + (prior - self._last_prior)
            start[:, 0] = np.maximum(start[:, 0], 1e-3)
        self._markers = None if markers is None else self._anchors(start, *markers)
        depth_m = np.asarray(depth_raw, float) * depth_scale_m
        warm = self._last is not None
        obs = self._fit(depth_m, prior, start, warm)
        if not np.all(obs.trusted) and warm:
            # The last estimate may have gone to the wrong side of a bend: from the motors'.
            again = self._fit(depth_m, prior, prior, False)
            if (again.trusted.sum(), -np.sum(again.median_m)) > \
                    (obs.trusted.sum(), -np.sum(obs.median_m)):
                obs = again
        # The next frame starts from this fit where it is trusted, from the motors where not.
        self._last = np.where(obs.trusted[:, None], obs.bend, prior)
        self._last_prior = prior
        return obs

    def _anchors(self, start, features, offsets, quads) -> tuple:
        """(anchors (N, 3) base frame, NaN rows; offsets (N, 3); the quads (M, 4, 2) to leave
        out of the body): a marker found this frame its quad, one found before and not now
        (a cable across it, turned away) its last quad moved as the prediction moved, for its
        plate stands off the body whether the detector reads it or not."""
        m = self.model
        features = np.asarray(features, float)
        seen = np.all(np.isfinite(features), axis=1)
        anchors = np.full((m.sections, 3), np.nan)
        if np.any(seen):
            anchors[seen] = transform_points(m.base_T_cam, points_from_features(
                features[seen], m.intrinsics))
        # A marker far from where its section should be (a second tag with its id, a wild
        # depth) anchors nothing: the points judge that section alone.
        predicted = feature_points(start, offsets)
        with np.errstate(invalid="ignore"):
            far = np.linalg.norm(anchors - predicted, axis=1) > self.settings.gate_m
        anchors[far] = np.nan
        quads = np.asarray(quads, float)
        centres, _ = m.marker_view(start, m.markers)
        at = project(centres, m.intrinsics)
        if self._quads is None or len(self._quads) != len(quads):
            self._quads, self._quad_at = np.full_like(quads, np.nan), np.full_like(at, np.nan)
        found = np.all(np.isfinite(quads), axis=(1, 2))
        self._quads[found], self._quad_at[found] = quads[found], at[found]
        moved = self._quads + (at - self._quad_at)[:, None, :]
        return anchors, np.asarray(offsets, float), np.where(found[:, None, None], quads, moved)

    def _fit(self, depth_m, prior, start, warm: bool) -> MarkerlessObservation:
        m = self.model
        radius = m.body_radius_m
        anchors, offsets, quads = self._markers or (None, m.marker_offset_m, None)
        if anchors is not None:
            start = anchored_start(start, anchors, offsets)
        points = body_points(depth_m, start, m.intrinsics, m.cam_T_base, radius, self.settings,
                             self._rng, quads)
        anchored = anchors is not None and np.any(np.isfinite(anchors))
        if len(points) == 0 and not anchored:
            return self._untrusted(start, "has no depth points near where it should be")
        settings = dataclasses.replace(self.settings, max_evaluations=(
            self.settings.warm_evaluations if warm else self.settings.max_evaluations))
        bend = fit_arcs(points, prior, start, radius, settings, self._rng, anchors,
                        offsets, m.fixed_lengths_m).bend
        return self._judge(bend, prior, points, anchors, offsets)

    def _judge(self, bend, prior, points, anchors=None, offsets=None) -> MarkerlessObservation:
        m, t, samples = self.model, self.trust, self.settings.tube_samples
        n = m.sections
        surface, seg = surface_distances(bend, points, m.body_radius_m, samples)
        surface = np.abs(surface)
        section = seg // samples
        counts = np.bincount(section, minlength=n)[:n]
        used = np.zeros((n, samples), bool)
        used[section, seg % samples] = True
        coverage = used.mean(axis=1)
        median = np.array([np.median(surface[section == k]) if counts[k] else np.inf
                           for k in range(n)])
        features = features_from_points(transform_points(
            m.cam_T_base, feature_points(bend, m.marker_offset_m)), m.intrinsics)
        in_image = m.intrinsics.contains(features[:, :2])
        gap = np.full(n, np.inf)
        if anchors is not None:
            with np.errstate(invalid="ignore"):
                gap = np.linalg.norm(feature_points(bend, offsets) - anchors, axis=1)
        why = []
        for k in range(n):
            if np.isfinite(gap[k]) and in_image[k]:
                why.append(None if gap[k] <= t.max_anchor_gap_m else
                           f"is fitted {gap[k] * 1e3:.0f} mm from its marker")
            elif counts[k] < t.min_points:
                why.append(f"has {counts[k]} depth points (fewer than {t.min_points})")
            elif coverage[k] < t.min_coverage:
                why.append(f"is seen along {coverage[k]:.0%} of its length (less than "
                           f"{t.min_coverage:.0%})")
            elif median[k] > t.max_median_m:
                why.append(f"fits its points to {median[k] * 1e3:.1f} mm (more than "
                           f"{t.max_median_m * 1e3:.1f} mm)")
            elif abs(bend[k, 0] - prior[k, 0]) > t.max_length_error_m:
                off = bend[k, 0] - prior[k, 0]
                why.append(f"is fitted {abs(off) * 1e3:.0f} mm {'longer' if off > 0 else 'shorter'}"
                           " than its tendons say")
            elif not in_image[k]:
                why.append("has its tip outside the image")
            else:
                why.append(None)
        trusted = np.array([w is None for w in why])
        return MarkerlessObservation(bend, np.where(trusted[:, None], features, np.nan), trusted,
                                     counts, coverage, median, tuple(why))

    def _untrusted(self, bend, why: str) -> MarkerlessObservation:
        n = self.model.sections
        return MarkerlessObservation(bend, np.full((n, 3), np.nan), np.zeros(n, bool),
                                     np.zeros(n, int), np.zeros(n), np.full(n, np.inf),
                                     (why,) * n)
