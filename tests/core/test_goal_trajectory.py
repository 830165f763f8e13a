"""Timed goal points, interpolated: checked against a second computation (each segment's own
linear blend) on random trajectories."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.goal_trajectory import GoalTrajectory

pytestmark = pytest.mark.sim_clock

points = st.lists(st.tuples(st.floats(0.01, 5.0), st.floats(-1, 1), st.floats(-1, 1),
                            st.floats(0.1, 2)), min_size=1, max_size=8)


@settings(max_examples=80, deadline=None)
@given(points, st.floats(0, 1))
def test_the_goal_between_two_points_is_their_blend_and_the_ends_are_held(rows, where):
    times = np.cumsum([r[0] for r in rows]) - rows[0][0]
    pts = np.array([r[1:] for r in rows])
    trajectory = GoalTrajectory(times, pts)
    for i in range(len(rows) - 1):
        t = times[i] + where * (times[i + 1] - times[i])
        expected = pts[i] + where * (pts[i + 1] - pts[i])
        assert np.allclose(trajectory.at(t), expected, atol=1e-9)
    assert np.allclose(trajectory.at(-3.0), pts[0])
    assert np.allclose(trajectory.at(times[-1] + 7.0), pts[-1])
    assert trajectory.at(np.array([0.0, times[-1]])).shape == (2, 3)


def test_a_trajectory_whose_times_go_back_is_refused():
    with pytest.raises(ValueError, match="must not decrease"):
        GoalTrajectory([0.0, 2.0, 1.0], np.zeros((3, 3)))
    with pytest.raises(ValueError, match="at least one"):
        GoalTrajectory([], np.zeros((0, 3)))
