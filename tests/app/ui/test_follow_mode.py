"""Follow mode and jogging through the app's runtime on the wall clock (the app's control
thread, the simulated robot): with Follow on and the robot running a goal is its reference at
once, one out of reach keeps the last, a Stop is not undone by a goal after it, and a jog moves
the goal only while its hold messages come."""

import time

import numpy as np

from app.config import load_config
from app.control.loop import Mode
from app.ui.follow_mode import JOG_HZ
from app.ui.runtime import OperatorRuntime
from core.amorph import Goal
from tests.app.waiting import wait_for

NEAR = (0.03, 0.0, 0.7)


def mode(rt):
    rec = rt.thread.latest().record
    return None if rec is None else rec.mode


def running_with_follow():
    rt = OperatorRuntime(load_config(None))
    rt.start_thread()
    rt.follow.enabled = True
    first = rt.set_goal(Goal(point_camera_m=NEAR))
    assert not first.following and first.preview.solution.reachable   # not running: a preview
    assert rt.start() is None
    assert wait_for(lambda: mode(rt) is Mode.RUNNING, 10)
    return rt


def reference_now(rt):
    return rt.thread.latest().record.reference


def test_a_goal_while_following_is_the_reference_at_once_and_one_out_of_reach_keeps_the_last():
    rt = running_with_follow()
    try:
        moved = rt.set_goal(Goal(point_camera_m=(0.0, 0.03, 0.7)))
        assert moved.following and moved.preview.solution.reachable
        assert rt.preview is moved.preview                 # a Start after a Stop resumes to it
        features = moved.preview.solution.features
        assert wait_for(lambda: np.allclose(reference_now(rt), features), 5)
        far = rt.set_goal(Goal(point_camera_m=(0.0, 0.9, 0.7)))
        assert far.following and not far.preview.solution.reachable
        time.sleep(0.3)
        rec = rt.thread.latest().record
        assert rec.mode is Mode.RUNNING and np.allclose(rec.reference, features)
        assert rt.preview is moved.preview
    finally:
        rt.close()


def test_after_a_stop_a_goal_is_a_preview_and_the_robot_holds_until_start():
    rt = running_with_follow()
    try:
        assert rt.stop() is None
        assert wait_for(lambda: mode(rt) is Mode.HOLDING, 5)
        held = rt.devices.actuator.accepted().copy()
        after = rt.set_goal(Goal(point_camera_m=(0.0, 0.03, 0.7)))
        assert not after.following
        time.sleep(0.5)
        assert mode(rt) is Mode.HOLDING
        np.testing.assert_array_equal(rt.devices.actuator.accepted(), held)
    finally:
        rt.close()


def test_a_jog_moves_the_goal_at_its_speed_while_held_and_not_after():
    rt = running_with_follow()
    try:
        start = np.asarray(rt.preview.solution.goal_camera_m)
        velocity = np.array([0.01, 0.0, 0.0])              # 10 mm/s along camera x
        points = []
        for _ in range(int(JOG_HZ)):                       # one second of hold messages
            points.append(rt.follow.jog_point(velocity))
            assert rt.set_goal(Goal(point_camera_m=tuple(points[-1]))).following  # as the panel
            time.sleep(1.0 / JOG_HZ)
        assert np.allclose(points[-1] - start, [0.01, 0.0, 0.0], atol=0.002)
        time.sleep(1.0)                                    # released: no message, no motion
        again = rt.follow.jog_point(velocity)              # a new hold starts from the goal
        assert np.allclose(again - points[-1], velocity / JOG_HZ, atol=1e-3)
    finally:
        rt.close()
