import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from core.camera_model import Intrinsics, deproject
from core.rotations import make_transform, wxyz_to_matrix
from core.view_geometry import image_plane, ray_to_pixel, tube_mesh

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock

INTR = Intrinsics(cx=630.0, cy=370.0)
quats = st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda q: np.linalg.norm(q) > 0.1)


@given(quats, st.floats(0, 1279), st.floats(0, 719), st.floats(0.3, 3.0))
def test_a_ray_through_a_pixel_comes_back_to_it(q, u, v, distance):
    world_T_cam = make_transform(wxyz_to_matrix(q), [0.1, -0.2, 0.3])
    # A ray from a viewer elsewhere, aimed at the point that pixel (u, v) shows at 0.9 m.
    target_cam = deproject(np.array([u, v]), 0.9, INTR)
    viewer_cam = np.array([0.05, -0.03, -0.4])
    o = world_T_cam[:3, :3] @ viewer_cam + world_T_cam[:3, 3]
    # Where the camera ray of (u, v) meets the image plane at the given distance.
    on_plane_cam = target_cam * distance / 0.9
    d = world_T_cam[:3, :3] @ (on_plane_cam - viewer_cam)
    uv = ray_to_pixel(o, d, world_T_cam, INTR, distance)
    np.testing.assert_allclose(uv, [u, v], atol=1e-6)
    # Just beyond the image's edge: a miss.
    beyond = deproject(np.array([-0.6, v]), distance, INTR)
    assert ray_to_pixel(o, world_T_cam[:3, :3] @ (beyond - viewer_cam), world_T_cam, INTR,
                        distance) is None


def test_plane_corners_are_the_image_corners():
    world_T_cam = np.eye(4)
    pose, w, h = image_plane(world_T_cam, INTR, 2.0)
    corner = pose[:3, 3] + np.array([-w / 2, -h / 2, 0.0])      # top-left edge of pixel (0, 0)
    np.testing.assert_allclose(corner[:2] * INTR.fx / 2.0 + [INTR.cx, INTR.cy], [-0.5, -0.5])
    assert ray_to_pixel([0, 0, 0], [0, 0, -1.0], world_T_cam, INTR, 2.0) is None   # behind
    assert ray_to_pixel([0, 0, 0], [10.0, 0, 1.0], world_T_cam, INTR, 2.0) is None  # outside
    assert ray_to_pixel([np.nan, 0, 0], [0, 0, 1.0], world_T_cam, INTR, 2.0) is None


def test_tube_mesh_is_a_closed_ring_strip():
    frames = np.repeat(np.eye(4)[None], 5, axis=0)
    frames[:, 2, 3] = np.linspace(0, 0.2, 5)
    verts, faces = tube_mesh(frames, 0.02, 8)
    assert verts.shape == (40, 3) and faces.shape == (2 * 4 * 8, 3)
    np.testing.assert_allclose(np.hypot(verts[:, 0], verts[:, 1]), 0.02, rtol=1e-6)
    assert faces.max() == 39
