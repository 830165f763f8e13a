import cv2
import numpy as np
import pytest

from core.camera_model import Intrinsics
from core.perception import depth_at_marker, diagonal_intersection, make_detector, observe

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock


def test_diagonal_intersection_is_projective_centre():
    # A square seen in perspective: the diagonals meet at the image of its centre, not the mean.
    k = np.array([[900.0, 0, 640], [0, 900, 360], [0, 0, 1]])
    sq = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0.0]]) * 0.02
    rot, _ = cv2.Rodrigues(np.array([0.9, 0.3, 0.0]))
    pts = sq @ rot.T + [0.05, 0.02, 0.5]
    uv = (pts @ k.T)[:, :2] / (pts @ k.T)[:, 2:]
    centre = k @ np.array([0.05, 0.02, 0.5])
    np.testing.assert_allclose(diagonal_intersection(uv), centre[:2] / centre[2], atol=1e-9)
    assert np.linalg.norm(uv.mean(axis=0) - centre[:2] / centre[2]) > 0.05


def test_depth_is_robust_to_holes_and_nan():
    depth = np.full((100, 100), 700.0)
    depth[40:60, 40:50] = 0          # holes
    depth[45, 45:60] = np.nan        # invalid
    depth[52, 52] = 5000             # one wild pixel
    corners = np.array([[30, 30], [70, 30], [70, 70], [30, 70]], float)
    assert abs(depth_at_marker(depth, 0.001, corners) - 0.7) < 1e-12
    assert np.isnan(depth_at_marker(np.zeros((100, 100)), 0.001, corners))


def test_observe_finds_rendered_marker_and_ignores_foreign_ids():
    intr = Intrinsics()
    img = np.full((720, 1280), 200, np.uint8)
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    for marker_id, x in ((1, 300), (7, 800)):
        m = cv2.aruco.generateImageMarker(dictionary, marker_id, 60)
        img[300:360, x:x + 60] = m
    depth = np.full((720, 1280), 650, np.uint16)
    obs = observe(img, depth, 0.001, 2, make_detector(), intr)
    assert obs.visible.tolist() == [False, True]
    np.testing.assert_allclose(obs.features[1, :2], [329.5, 329.5], atol=0.3)
    np.testing.assert_allclose(np.exp(obs.features[1, 2]), 0.65)
    assert np.all(np.isnan(obs.features[0]))
