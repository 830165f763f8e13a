"""Goals followed one after another: a reachable one is sent to the loop as a moving reference,
an unreachable one keeps the last and says why, and a goal overtaken while it waited for the
solver is dropped so that the newest always wins."""

import threading
import time

import numpy as np
import pytest

from app.config import load_config
from app.config.robot_model import model_from_config
from app.control.goal_follower import GoalFollower
from app.control.moving_reference import MovingReference
from core.amorph import Goal, SolverOptions

pytestmark = pytest.mark.sim_clock

MODEL = model_from_config(load_config(None))


def follower():
    sent = []
    return GoalFollower(MODEL, lambda command, payload: sent.append((command, payload)),
                        SolverOptions(), MODEL.retracted_bend()), sent


def test_a_reachable_goal_is_sent_and_an_unreachable_one_keeps_the_last():
    f, sent = follower()
    near = f.follow(Goal(point_camera_m=(0.03, 0.0, 0.7)))
    assert near.sent and not near.skipped
    (command, moving), = sent
    assert command == "follow_reference" and isinstance(moving, MovingReference)
    assert np.allclose(MODEL.tips_camera(moving.lengths_m)[-1], (0.03, 0.0, 0.7), atol=1e-3)
    far = f.follow(Goal(point_camera_m=(0.0, 0.9, 0.7)))
    assert far.skipped and len(sent) == 1 and f.skipped == 1
    assert "beyond its reach" in f.why
    assert f.last is near.solution                   # the reference in force is the last reached
    assert f.follow(Goal(point_camera_m=(0.0, 0.03, 0.7))).sent and f.why is None


def test_a_goal_overtaken_while_it_waits_is_dropped_and_the_newest_is_solved():
    f, sent = follower()
    results = {}

    def ask(name, point):
        results[name] = f.follow(Goal(point_camera_m=point))

    with f._lock:                                    # a solve in progress
        older = threading.Thread(target=ask, args=("older", (0.03, 0.0, 0.7)))
        older.start()
        while f._newest < 1:
            time.sleep(0.001)
        newer = threading.Thread(target=ask, args=("newer", (0.0, 0.03, 0.7)))
        newer.start()
        while f._newest < 2:
            time.sleep(0.001)
    older.join(5)
    newer.join(5)
    assert results["older"].solution is None and not results["older"].sent
    assert results["newer"].sent and len(sent) == 1
