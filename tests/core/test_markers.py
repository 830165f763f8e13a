"""Several markers per tip: the layout, and which one a section is read from."""

import numpy as np
import pytest

from core.markers import MarkerLayout

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock

LAYOUT = MarkerLayout.of(2, (0.0, 0.035, 0.0), [(1, (0.0, 0.012, 0.022), (0.0, 0.5, 0.866)),
                                                 (0, (0.035, 0.0, 0.0), (1.0, 0.0, 0.0))])


def test_the_sections_own_markers_come_first_then_the_extras_in_order():
    assert LAYOUT.count == 4
    np.testing.assert_array_equal(LAYOUT.sections, [0, 1, 1, 0])
    np.testing.assert_allclose(np.linalg.norm(LAYOUT.normals, axis=1), 1.0)
    np.testing.assert_allclose(LAYOUT.normals[0], [0.0, 1.0, 0.0])    # along its offset


def test_own_first_then_the_one_in_use_then_the_first_extra():
    both = np.array([True, True, True, True])
    np.testing.assert_array_equal(LAYOUT.choose(both, 2), [0, 1])
    no_own_1 = np.array([True, False, True, False])
    np.testing.assert_array_equal(LAYOUT.choose(no_own_1, 2), [0, 2])
    nothing_for_0 = np.array([False, True, False, False])
    np.testing.assert_array_equal(LAYOUT.choose(nothing_for_0, 2), [-1, 1])
