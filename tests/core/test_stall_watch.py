"""Noticing a reference the robot cannot reach."""

import numpy as np
import pytest

from core.stall_watch import StallSettings, StallWatch, stall_cause, stuck_section

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock

REF = np.array([[600.0, 300.0, np.log(0.7)], [620.0, 420.0, np.log(0.72)]])


def feats(px_error):
    f = REF.copy()
    f[:, 0] += px_error
    return f


def test_a_falling_error_never_stalls_a_flat_one_does_after_the_timeout():
    watch = StallWatch(StallSettings(timeout_s=4.0))
    for k in range(100):                                  # 10 s of exponential decay
        assert not watch.update(k * 0.1, feats(200 * 0.95 ** k + 5.0 * (k < 60)), REF)
    watch.reset()
    stalled = [watch.update(k * 0.1, feats(20.0 + 0.01 * np.sin(k)), REF) for k in range(60)]
    assert not any(stalled[:41]) and all(stalled[42:])


def test_a_settled_robot_is_not_stalled():
    watch = StallWatch(StallSettings(timeout_s=1.0))
    assert not any(watch.update(k * 0.1, feats(1.0), REF) for k in range(100))
    assert not watch.unsettled(feats(1.0), REF).any() and watch.unsettled(feats(5.0), REF).all()


def test_the_cause_a_stop_or_a_slack_tendon_and_the_section_named():
    accepted = np.array([[0.12, 0.13, 0.14], [0.15, 0.2, 0.16]])
    seen = accepted.copy()
    assert stall_cause(0, accepted, seen, 0.08, 0.2) is None
    assert "tendon 2 is at its longest stop (200 mm)" in stall_cause(1, accepted, seen, 0.08, 0.2)
    seen[0, 2] = 0.13
    assert "tendon 3 is slack" in stall_cause(0, accepted, seen, 0.08, 0.2)
    unsettled = np.array([True, True])
    assert stuck_section(unsettled, [None, "x"]) == 1      # the one with a cause
    assert stuck_section(unsettled, [None, None]) == 0     # else the base-most unsettled
