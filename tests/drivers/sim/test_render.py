"""The simulated camera's renderer: redrawing only what changed gives the frame a full redraw
gives, and the noise and holes are still everywhere."""

import cv2
import numpy as np
import pytest

from app.config import load_config
from app.config.robot_model import model_from_config
from core.tendons import bend_from_lengths
from drivers.sim.depth_field import interpolate, linear_taps
from drivers.sim.render import RenderParams, SceneRenderer

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock

NOISELESS = RenderParams(image_noise_std=0.0, depth_subpixel_std=0.0, depth_correlated_std=0.0,
                         depth_dropout=0.0, depth_edge_holes=0.0)


def renderer(params):
    model = model_from_config(load_config(None))
    return SceneRenderer(model.intrinsics, model.cam_T_base, 2, params)


def bend(rows):
    return bend_from_lengths(np.array(rows, float), 0.02)


A = bend([[0.10, 0.10, 0.10], [0.10, 0.10, 0.10]])
B = bend([[0.16, 0.12, 0.14], [0.10, 0.15, 0.12]])
C = bend([[0.09, 0.13, 0.11], [0.14, 0.10, 0.12]])


def test_a_frame_after_others_equals_the_same_frame_drawn_afresh():
    moving = renderer(NOISELESS)
    for q in (A, B, C, A):
        moving.render(q)
    color, depth = moving.render(B)
    color0, depth0 = renderer(NOISELESS).render(B)
    assert np.array_equal(color, color0) and np.array_equal(depth, depth0)


def test_noise_and_holes_are_fresh_on_the_robot_and_present_everywhere():
    noisy, clean = renderer(RenderParams()), renderer(NOISELESS)
    c0, d0 = clean.render(B)
    frames = [noisy.render(B) for _ in range(6)]
    body = d0 < clean._background_depth * 1e3 - 5     # the robot, in front of the static scene
    for color, depth in frames:
        diff = color.astype(float) - c0
        assert 1.5 < diff[~body].std() < 2.5 and 1.5 < diff[body].std() < 2.5
        assert 0.005 < np.mean(depth == 0) < 0.1 and np.mean(depth[body] == 0) > 0.005
    # On the robot every frame has its own noise.
    robot = [d.astype(float)[body] for _, d in frames]
    assert all(np.mean(robot[0] != r) > 0.3 for r in robot[1:])
    # The frames are new arrays: keeping one does not see the next.
    kept = frames[0][0].copy()
    noisy.render(C)
    assert np.array_equal(kept, frames[0][0])


def test_the_depth_field_of_a_box_is_that_box_of_cv2_resize():
    coarse = np.random.default_rng(1).normal(size=(6, 10)).astype(np.float32)
    expected = cv2.resize(coarse, (1280, 720), interpolation=cv2.INTER_LINEAR)
    rows, cols = linear_taps(720, 6), linear_taps(1280, 10)
    for x0, y0, x1, y1 in ((0, 0, 1280, 720), (517, 33, 790, 401)):
        got = interpolate(interpolate(coarse.T, rows, y0, y1).T, cols, x0, x1)
        np.testing.assert_allclose(got, expected[y0:y1, x0:x1], atol=1e-5)


def test_without_markers_the_body_is_drawn_and_no_marker_is_found():
    """[sim] draw_markers = false (markerless tracking): the same body in depth, no marker."""
    import dataclasses

    from core.perception import make_detector, observe

    model = model_from_config(load_config(None))
    with_markers = renderer(NOISELESS).render(B)
    without = renderer(dataclasses.replace(NOISELESS, draw_markers=False)).render(B)
    seen = [observe(color, depth, 0.001, 2, make_detector(), model.intrinsics).visible
            for color, depth in (with_markers, without)]
    assert seen[0].all() and not seen[1].any()
    body = (without[1] > 0) & (without[1] < 1500)          # nearer than the wall: the robot
    assert body.sum() > 2000


def test_flying_pixels_lie_between_the_edges_sides_and_nowhere_else():
    """depth_flying_pixels = 1: every depth edge pixel left with a depth has one strictly
    between its two sides' (a stereo camera's flying pixel); off the edges, and with none, the
    frame is the noiseless one."""
    import dataclasses

    clean = renderer(NOISELESS).render(B)[1].astype(float)
    flying = renderer(dataclasses.replace(NOISELESS, depth_flying_pixels=1.0)).render(B)[1]
    kernel = np.ones((3, 3), np.uint8)
    near, far = cv2.erode(clean, kernel), cv2.dilate(clean, kernel)
    edges, plain = far - near > 31, far - near < 29      # 30 mm, either side of the z16 rounding
    np.testing.assert_array_equal(flying[plain], clean[plain])
    between = (flying[edges] > near[edges]) & (flying[edges] < far[edges])
    assert edges.sum() > 500 and between.mean() > 0.9, (edges.sum(), between.mean())
    assert np.array_equal(renderer(NOISELESS).render(B)[1], clean.astype(np.uint16))
