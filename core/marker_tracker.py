"""Marker tracking in regions of interest: detect each tip marker in a window around where it is
predicted to be, instead of in the whole frame.

A window is the bounding box of the marker's last corners moved by the predicted pixel motion
(the model's image of the commanded tendon motion, core.servo.limits.ServoStep.feature_velocity),
padded by a margin.
ArUco's detection is local (adaptive threshold windows of at most 23 px, contours, corner
refinement in 5 px windows), so a marker well inside its window is found with the same corners as
in the whole frame, provided the size filters are the same in pixels: the detector's perimeter
limits are fractions of the image's larger side, so they are rescaled for each window. Two more
things keep it exact (checked bit for bit on simulated frames): the window's edges are replicated
outward, so that a shape its edge cuts does not become a quad that takes the marker's candidates
with it, and the corners are refined in frame coordinates (core.perception.refine_corners).

The whole frame is searched instead (in the same call) when a marker has no last position, when
its window does not hold exactly one marker with its id (it jumped, vanished, or a twin came into
view), and every `full_frame_every` frames, which also finds a second tag with a robot id that
appeared outside the windows. Depth is read only at the markers (core.perception).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from core.camera_model import Intrinsics
from core.perception import (
    Observation,
    gray_image,
    make_detector,
    observation_from_markers,
    observe,
    refine_corners,
)

_WINDOW_PAD_PX = 16
_MERGE_AREA_PX = 10_000


@dataclass(frozen=True)
class TrackerSettings:
    full_frame_every: int = 150     # frames between full-frame searches, >= 1 (1: always full)
    margin_px: float = 16.0         # around the predicted quad: > the 11 px half threshold window
    margin_side_fraction: float = 0.25  # plus this fraction of the marker's side


@dataclass(frozen=True)
class TrackerReport:
    full_frame: bool                # the whole frame was searched this time
    why: str | None                 # why it was, or None
    windows: tuple = ()             # (x0, y0, x1, y1) of each window searched (close ones merged)


class MarkerTracker:
    """Stateful: one per camera stream. Not thread-safe (the control loop's thread owns it)."""

    def __init__(self, sections: int, settings: TrackerSettings = TrackerSettings()):
        if settings.full_frame_every < 1:
            raise ValueError("full_frame_every must be >= 1")
        self.sections = sections
        self.settings = settings
        self._full = make_detector()
        self._params = self._full.getDetectorParameters()
        self._min_rate = self._params.minMarkerPerimeterRate
        self._max_rate = self._params.maxMarkerPerimeterRate
        self._window_detectors: dict[tuple[int, int], cv2.aruco.ArucoDetector] = {}
        self._corners: np.ndarray | None = None     # (N, 4, 2) last found, NaN where not
        self._gray: np.ndarray | None = None
        self._since_full = 0

    def observe(self, color_bgr: np.ndarray, depth_raw: np.ndarray, depth_scale_m: float,
                intrinsics: Intrinsics, shift_px: np.ndarray | None = None,
                wanted: np.ndarray | None = None) -> tuple[Observation, TrackerReport]:
        """Observation of the frame (as core.perception.observe) and how it was found.
        shift_px: (N, 2) predicted motion of each marker since the last frame, or None.
        wanted: (N,) bool, the markers the caller needs this frame (None: all). The others are
        looked for only in the full searches, so that a spare marker out of view does not make
        every frame a full search."""
        n = self.sections
        h, w = color_bgr.shape[:2]
        wanted = np.ones(n, bool) if wanted is None else np.asarray(wanted, bool)
        why = self._full_frame_reason(wanted)
        windows: list[tuple[int, int, int, int]] = []
        if why is None:
            shift = np.zeros((n, 2)) if shift_px is None else np.asarray(shift_px, float)
            if not np.all(np.isfinite(shift)):
                shift = np.zeros((n, 2))
            found: dict[int, np.ndarray] = {}
            tracked = [k for k in range(n) if wanted[k]]
            for box, members in _merged([self._window_of(k, shift[k], w, h) for k in tracked],
                                        tracked):
                quads = self._detect_in(color_bgr, box, w, h)
                windows.append(box)
                for k in members:
                    mine = quads.get(k, [])
                    if len(mine) != 1:
                        why = (f"marker {k} not found in its window" if not mine
                               else f"marker {k} seen twice in its window")
                        break
                    found[k] = mine[0]
                if why is not None:
                    break
        if why is None:
            self._since_full += 1
            obs = observation_from_markers(list(found.values()), list(found), depth_raw,
                                           depth_scale_m, n, intrinsics)
            self._corners = obs.corners.copy()
            return obs, TrackerReport(False, None, tuple(windows))
        obs = observe(color_bgr, depth_raw, depth_scale_m, n, self._full, intrinsics)
        self._since_full = 0
        # Only markers found once are tracked; the others keep the next frame a full search.
        self._corners = obs.corners.copy()
        return obs, TrackerReport(True, why, tuple(windows))

    # ------------------------------------------------------------------ internals

    def _full_frame_reason(self, wanted: np.ndarray) -> str | None:
        if self._corners is None:
            return "no last position"
        if self._since_full + 1 >= self.settings.full_frame_every:
            return f"every {self.settings.full_frame_every} frames"
        missing = np.flatnonzero(~np.all(np.isfinite(self._corners), axis=(1, 2)) & wanted)
        if missing.size:
            return f"marker {int(missing[0])} was not seen last frame"
        return None

    def _window_of(self, k: int, shift: np.ndarray, w: int, h: int) -> tuple[int, int, int, int]:
        quad = self._corners[k]
        lo, hi = quad.min(axis=0), quad.max(axis=0)
        side = float(np.max(hi - lo))
        pad = self.settings.margin_px + self.settings.margin_side_fraction * side
        # Centred where the marker is predicted: the prediction errs by about 3 px at most in
        # the servo runs (the plant lags the command), far inside the margin.
        lo = lo + shift - pad
        hi = hi + shift + pad
        return (max(math.floor(lo[0]), 0), max(math.floor(lo[1]), 0),
                min(math.ceil(hi[0]) + 1, w), min(math.ceil(hi[1]) + 1, h))

    def _detect_in(self, color_bgr, box, w: int, h: int) -> dict[int, list[np.ndarray]]:
        """The markers found in a window: id -> corners (4, 2) in frame coordinates."""
        x0, y0, x1, y1 = box
        if x1 - x0 < 8 or y1 - y0 < 8:
            return {}
        # Where the window's edge cuts a shape (the body), OpenCV sees a quad touching the image
        # border; near a marker it joins the marker's group of candidates, and a group whose
        # largest quad is too near the border is dropped whole. Replicating the edge outward
        # moves those quads away. Not at the image's own edges: there the full frame has the
        # same border, and its rule (minDistanceToBorder) must act the same.
        left, top = _WINDOW_PAD_PX * (x0 > 0), _WINDOW_PAD_PX * (y0 > 0)
        right, bottom = _WINDOW_PAD_PX * (x1 < w), _WINDOW_PAD_PX * (y1 < h)
        gray = self._gray_buffer(h, w)
        gray[y0:y1, x0:x1] = gray_image(color_bgr[y0:y1, x0:x1])
        padded = cv2.copyMakeBorder(gray[y0:y1, x0:x1], top, bottom, left, right,
                                    cv2.BORDER_REPLICATE)
        corners, ids, _ = self._window_detector(max(padded.shape), max(w, h)).detectMarkers(padded)
        out: dict[int, list[np.ndarray]] = {}
        if ids is None or len(corners) == 0:
            return out
        offset = np.array([x0 - left, y0 - top], np.float32)
        for c, i in zip(corners, np.ravel(ids), strict=True):
            # Refined in frame coordinates, on the frame-sized buffer (see refine_corners).
            out.setdefault(int(i), []).append(
                refine_corners(gray, c.reshape(4, 2) + offset, self._params))
        return out

    def _window_detector(self, window_side: int, frame_side: int) -> cv2.aruco.ArucoDetector:
        """A detector for windows of this larger side. The perimeter limits are fractions of the
        image's larger side: rescaled, so that they are the frame's in pixels (OpenCV truncates
        rate x side to whole pixels; the 1e-6 keeps float error from losing one)."""
        key = (window_side, frame_side)
        detector = self._window_detectors.get(key)
        if detector is None:
            params = self._full.getDetectorParameters()
            params.minMarkerPerimeterRate = (self._min_rate * frame_side + 1e-6) / window_side
            params.maxMarkerPerimeterRate = (self._max_rate * frame_side + 1e-6) / window_side
            detector = cv2.aruco.ArucoDetector(self._full.getDictionary(), params)
            self._window_detectors[key] = detector
        return detector

    def _gray_buffer(self, h: int, w: int) -> np.ndarray:
        """A frame-sized grey image that holds this frame's pixels inside the windows only."""
        if self._gray is None or self._gray.shape != (h, w):
            self._gray = np.zeros((h, w), np.uint8)
        return self._gray


def _merged(boxes, markers=None) -> list[tuple[tuple[int, int, int, int], list[int]]]:
    """Windows that lie close together become one (their bounding box), when that adds less
    area than a detection's fixed cost is worth: one detection call costs about as much as
    _MERGE_AREA_PX more pixels. markers: the marker of each box (default 0, 1, ...). Returns
    (box, the markers it holds)."""
    groups: list[tuple[tuple[int, int, int, int], list[int]]] = []
    for k, box in zip(range(len(boxes)) if markers is None else markers, boxes, strict=True):
        for g, (other, members) in enumerate(groups):
            union = (min(box[0], other[0]), min(box[1], other[1]),
                     max(box[2], other[2]), max(box[3], other[3]))
            if _area(union) - _area(box) - _area(other) < _MERGE_AREA_PX:
                groups[g] = (union, [*members, k])
                break
        else:
            groups.append((box, [k]))
    return groups


def _area(box) -> int:
    return max(box[2] - box[0], 0) * max(box[3] - box[1], 0)
