"""The marker speed bound against finite differences of the forward kinematics."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from core.observation_gates import max_marker_speed_mps
from core.pcc import feature_points
from core.shape_jacobian import shape_jacobian
from core.tendons import bend_from_lengths

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock

RADIUS = 0.02
OFFSET = np.array([0.0, 0.035, 0.0])
SPEED = 0.02


def markers(lengths):
    return feature_points(bend_from_lengths(lengths, RADIUS), OFFSET)


@given(st.lists(st.floats(0.08, 0.20), min_size=6, max_size=6),
       st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6))
def test_no_marker_moves_faster_than_the_bound(lengths, direction):
    lengths = np.array(lengths).reshape(2, 3)
    velocity = SPEED * np.array(direction).reshape(2, 3)    # every tendon within the limit
    bound = max_marker_speed_mps(shape_jacobian(lengths, RADIUS, OFFSET), SPEED)
    dt = 1e-4
    moved = np.linalg.norm(markers(lengths + velocity * dt) - markers(lengths), axis=1) / dt
    assert np.all(moved <= bound * (1 + 1e-3) + 1e-9)


def test_the_bound_is_not_wildly_loose():
    lengths = np.array([[0.12, 0.14, 0.13], [0.16, 0.12, 0.14]])
    bound = max_marker_speed_mps(shape_jacobian(lengths, RADIUS, OFFSET), SPEED)
    rng = np.random.default_rng(1)
    fastest = 0.0
    for _ in range(2000):
        v = SPEED * rng.choice([-1.0, 1.0], size=(2, 3))
        moved = (markers(lengths + v * 1e-5) - markers(lengths)) / 1e-5
        fastest = max(fastest, float(np.linalg.norm(moved, axis=1).max()))
    assert bound < 4 * fastest
