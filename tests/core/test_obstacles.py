"""Closed-form clearances of spheres and boxes against trimesh's proximity queries on their
meshes (an independent computation), and their gradients against finite differences."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core import obstacles as ob
from core.rotations import make_transform, rotvec_to_matrix

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock

coords = st.floats(-0.2, 0.2)
point_lists = st.lists(st.tuples(coords, coords, coords), min_size=1, max_size=12)


def mesh_only(obstacle):
    return ob.Obstacle(obstacle.mesh, obstacle.name)


def moved_box():
    pose = make_transform(rotvec_to_matrix([0.3, -0.5, 0.8]), [0.02, -0.01, 0.05])
    return ob.transformed(ob.box([0.01, 0.0, -0.02], [0.06, 0.04, 0.08]), pose)


@settings(max_examples=60, deadline=None)
@given(point_lists)
def test_box_distance_equals_the_mesh_query(points):
    pts = np.array(points)
    box = moved_box()
    d, g = ob.clearances(pts, (box,), horizon_m=np.inf)
    d_mesh, g_mesh = ob.clearances(pts, (mesh_only(box),), horizon_m=np.inf)
    np.testing.assert_allclose(d, d_mesh, atol=1e-9)
    outside = d > 1e-6          # the gradient is unique off the surface and outside
    np.testing.assert_allclose(g[outside], g_mesh[outside], atol=1e-6)


@settings(max_examples=60, deadline=None)
@given(point_lists)
def test_sphere_distance_is_conservative_against_its_mesh_and_close(points):
    pts = np.array(points)
    sphere = ob.sphere([0.01, 0.02, -0.01], 0.05)
    d, _ = ob.clearances(pts, (sphere,), horizon_m=np.inf)
    d_mesh, _ = ob.clearances(pts, (mesh_only(sphere),), horizon_m=np.inf)
    assert np.all(d <= d_mesh + 1e-9)
    assert np.all(d >= d_mesh - 0.03 * 0.05)      # the mesh is within 3 % of the radius
    assert ob.min_clearance(pts, (sphere,)) == d.min()


@settings(max_examples=40, deadline=None)
@given(st.tuples(coords, coords, coords))
def test_gradients_are_those_of_the_distance(point):
    p = np.array(point)
    for obstacle in (moved_box(), ob.sphere([0.0, 0.01, 0.02], 0.04)):
        d, g = obstacle.primitive.signed_distance(p[None, :])
        h = 1e-6
        fd = np.array([(obstacle.primitive.signed_distance((p + h * e)[None, :])[0]
                        - obstacle.primitive.signed_distance((p - h * e)[None, :])[0])[0] / (2 * h)
                       for e in np.eye(3)])
        if np.linalg.norm(fd) > 0.999:            # away from the creases, where it is smooth
            np.testing.assert_allclose(g[0], fd, atol=1e-4)
