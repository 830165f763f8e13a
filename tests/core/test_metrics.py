import numpy as np
import pytest

from core.metrics import error_norms, rise_time, servo_metrics, settling_time

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock


def test_first_order_decay_times():
    t = np.arange(0, 30.0001, 0.01)
    norm = 100 * np.exp(-0.5 * t)
    # 90 % -> 10 %: ln(9)/0.5; 80 % -> 20 %: ln(4)/0.5; 5 %: ln(20)/0.5; 10 %: ln(10)/0.5.
    assert abs(rise_time(t, norm, 0.9, 0.1) - np.log(9) / 0.5) < 0.02
    assert abs(rise_time(t, norm, 0.8, 0.2) - np.log(4) / 0.5) < 0.02
    assert abs(settling_time(t, norm, 0.05) - np.log(20) / 0.5) < 0.02
    assert abs(settling_time(t, norm, 0.10) - np.log(10) / 0.5) < 0.02


def test_never_settles_is_none_and_late_excursion_counts():
    t = np.arange(0, 10, 0.1)
    assert settling_time(t, np.full_like(t, 5.0), 0.05) is None
    norm = 100 * np.exp(-t)
    norm[80] = 50
    assert abs(settling_time(t, norm, 0.05) - t[81]) < 1e-9


def test_servo_metrics_definitions():
    t = np.arange(0, 10, 0.1)
    ref = np.array([[100.0, 100.0, np.log(0.7)], [200.0, 200.0, np.log(0.7)]])
    feats = np.repeat(ref[None], len(t), axis=0)
    decay = np.exp(-t)[:, None]
    feats[:, 1, 0] += 30 * decay[:, 0]
    feats[:, 1, 1] += 40 * decay[:, 0]
    feats[:, 1, 2] = np.log(0.7 + 0.002 * decay[:, 0])
    n = error_norms(feats, ref)
    np.testing.assert_allclose(n["task_px"][0], 50.0)
    np.testing.assert_allclose(n["task_mm"][0], 2.0, rtol=1e-9)
    m = servo_metrics(t, feats, ref)
    assert m["converged"] and m["overshoot_percent"] == 0.0
    assert m["steady_state"]["task_px"] < 0.05
    feats[-20:, 1, 0] = ref[1, 0] - 3.0   # swings 10 % past the reference
    assert abs(servo_metrics(t, feats, ref)["overshoot_percent"] - 10.0) < 1e-6
