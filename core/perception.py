"""Features from an RGB-D frame: ArUco marker centres (u, v) and the depth there -> [u, v, log Z].

Marker k is on the tip of section k (ids 0..N-1 of DICT_4X4_50). The centre is the intersection of
the marker's diagonals, the exact image of the square's centre under perspective (the mean of the
corners is not). The depth is the median of the valid depth pixels inside the inner part of the
marker, so holes (0), NaN and a few wild pixels do not move it.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from core.camera_model import Intrinsics

ARUCO_DICTIONARY = cv2.aruco.DICT_4X4_50
_MARKER_BITS = 4          # DICT_4X4: 4x4 bits inside the border


@dataclass(frozen=True)
class Observation:
    features: np.ndarray   # (N, 3) rows [u, v, log Z]; NaN rows where not visible
    visible: np.ndarray    # (N,) bool: marker found and depth valid
    corners: np.ndarray    # (N, 4, 2) detected corners (NaN if not found)
    depth_missing: np.ndarray  # (N,) bool: marker found but no valid depth at it
    duplicated: np.ndarray | None = None   # (N,) bool: the id was seen twice (both ignored)


def make_detector() -> cv2.aruco.ArucoDetector:
    """The ArUco detector of the robot's markers, without its own corner refinement: use
    detect_markers, which refines the corners itself (refine_corners)."""
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE
    return cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(ARUCO_DICTIONARY), params)


def refine_corners(gray: np.ndarray, quad, params: cv2.aruco.DetectorParameters) -> np.ndarray:
    """Sub-pixel corners (4, 2) of a detected quad, as ArUco's CORNER_REFINE_SUBPIX computes them
    (cornerSubPix, its window from the module size, its criteria), bit for bit.

    Done here rather than by the detector so that it runs in full-frame coordinates: cornerSubPix
    is iterative, and on a poorly conditioned corner the float rounding of other coordinates (a
    window's) can make it end 1 px away. gray: the frame (or a frame-sized buffer holding the
    pixels around the quad)."""
    q = np.ascontiguousarray(np.asarray(quad, np.float32).reshape(4, 1, 2))
    side = np.mean(np.linalg.norm(q[:, 0] - np.roll(q[:, 0], 1, axis=0), axis=1))
    modules = _MARKER_BITS + 2 * params.markerBorderBits
    win = min(max(1, round(params.relativeCornerRefinmentWinSize * float(side) / modules)),
              params.cornerRefinementWinSize)
    criteria = (cv2.TERM_CRITERIA_MAX_ITER | cv2.TERM_CRITERIA_EPS,
                params.cornerRefinementMaxIterations, params.cornerRefinementMinAccuracy)
    return cv2.cornerSubPix(gray, q, (win, win), (-1, -1), criteria).reshape(4, 2).astype(float)


def gray_image(image: np.ndarray) -> np.ndarray:
    """The grey image ArUco reads: BGR converted, grey passed through."""
    return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image


def detect_markers(gray: np.ndarray, detector: cv2.aruco.ArucoDetector
                   ) -> tuple[list[np.ndarray], list[int]]:
    """(corners (4, 2) per marker, ids) found in a grey frame, corners refined to sub-pixel."""
    corners, ids, _ = detector.detectMarkers(gray)
    if ids is None or len(corners) == 0:
        return [], []
    params = detector.getDetectorParameters()
    return ([refine_corners(gray, c, params) for c in corners],
            [int(i) for i in np.ravel(ids)])


def diagonal_intersection(corners) -> np.ndarray:
    """Intersection of the diagonals 0-2 and 1-3 of a quad (4, 2)."""
    c = np.asarray(corners, float)
    p, r = c[0], c[2] - c[0]
    q, s = c[1], c[3] - c[1]
    denom = r[0] * s[1] - r[1] * s[0]
    if abs(denom) < 1e-12:
        return c.mean(axis=0)
    t = ((q[0] - p[0]) * s[1] - (q[1] - p[1]) * s[0]) / denom
    return p + t * r


def depth_at_marker(depth_raw: np.ndarray, depth_scale_m: float, corners,
                    shrink: float = 0.5) -> float:
    """Median of the valid (finite, > 0) depths inside the marker shrunk about its centre, in m.

    depth_raw: (H, W) sensor units (uint16 z16, or float); metres = raw * depth_scale_m.
    Returns NaN when no valid pixel is there."""
    c = np.asarray(corners, float)
    centre = diagonal_intersection(c)
    inner = centre + shrink * (c - centre)
    h, w = depth_raw.shape
    x0, y0 = np.floor(inner.min(axis=0)).astype(int)
    x1, y1 = np.ceil(inner.max(axis=0)).astype(int) + 1
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
    if x0 >= x1 or y0 >= y1:
        return float("nan")
    mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
    cv2.fillConvexPoly(mask, np.round(inner - [x0, y0]).astype(np.int32), 1)
    values = depth_raw[y0:y1, x0:x1][mask.astype(bool)].astype(np.float64)
    values = values[np.isfinite(values) & (values > 0)]
    return float(np.median(values)) * depth_scale_m if values.size else float("nan")


def observe(color_bgr: np.ndarray, depth_raw: np.ndarray, depth_scale_m: float, sections: int,
            detector: cv2.aruco.ArucoDetector, intrinsics: Intrinsics) -> Observation:
    """Detect the tip markers in the whole frame and build the features of every section."""
    corners, ids = detect_markers(gray_image(color_bgr), detector)
    return observation_from_markers(corners, ids, depth_raw, depth_scale_m, sections, intrinsics)


def observation_from_markers(corners, ids, depth_raw: np.ndarray, depth_scale_m: float,
                             sections: int, intrinsics: Intrinsics) -> Observation:
    """Features from detected markers: corners a list of (4, 2) pixel quads, ids their ids.
    Ids outside 0..sections-1 are other tags in view; an id seen twice is ignored (both)."""
    feats = np.full((sections, 3), np.nan)
    quad = np.full((sections, 4, 2), np.nan)
    visible = np.zeros(sections, bool)
    no_depth = np.zeros(sections, bool)
    duplicated = np.zeros(sections, bool)
    ids = list(ids)
    for c, k in zip(corners, ids, strict=True):
        if not 0 <= k < sections:
            continue  # another tag in view
        if ids.count(k) > 1:
            duplicated[k] = True   # which one is the robot's? neither can be trusted
            continue
        quad[k] = c
        uv = diagonal_intersection(quad[k])
        z = depth_at_marker(depth_raw, depth_scale_m, quad[k])
        if np.isfinite(z) and intrinsics.contains(uv):
            feats[k] = [uv[0], uv[1], np.log(z)]
            visible[k] = True
        else:
            no_depth[k] = True
    return Observation(feats, visible, quad, no_depth, duplicated)
