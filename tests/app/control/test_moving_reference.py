"""A moving reference in the loop ("follow_reference"): it is servoed to without a Start, the
law keeps its state, the reference's own motion is fed forward, and a bad one is refused."""

import numpy as np
import pytest

from app.config import load_config
from app.config.robot_model import model_from_config
from app.control.clock import SimClock
from app.control.loop import ControlLoop, LoopSettings, Mode
from app.control.moving_reference import MovingReference
from app.devices.sim import make_sim_devices
from core.servo.laws import make_law
from tests.app.control.conftest import make_loop, run

pytestmark = pytest.mark.sim_clock

L0 = np.array([[0.12, 0.16, 0.15], [0.16, 0.12, 0.14]])
STEP = np.array([[0.001, -0.001, 0.0], [0.0, 0.001, -0.001]])      # 1 mm: below the speed limit


class CountingResets:
    """A law that counts its resets (the loop's own law inside)."""

    def __init__(self, law):
        self.law, self.resets = law, 0

    def reset(self):
        self.resets += 1
        self.law.reset()

    def __getattr__(self, name):
        return getattr(self.law, name)


def loop_at(lengths):
    """A loop on the simulated devices whose robot starts at lengths (N, T)."""
    cfg = load_config(None)
    model = model_from_config(cfg)
    clock = SimClock()
    dev = make_sim_devices(cfg, model, clock.now, start_lengths_m=lengths)
    dev.actuator.command(lengths)
    return ControlLoop(model, dev.camera, dev.actuator, clock, LoopSettings()), clock, model


def test_a_moving_reference_is_servoed_without_a_start_and_the_law_keeps_its_state():
    loop, clock, _dev, ref = make_loop()
    loop._law = CountingResets(make_law("paper"))
    loop.submit("set_reference", ref)
    loop.submit("start")
    run(loop, clock, 3)
    resets = loop._law.resets
    moved = loop.model.features_of_lengths(L0 + STEP)
    loop.submit("follow_reference", MovingReference(moved, L0 + STEP))
    recs = run(loop, clock, 2, start=3)
    assert all(r.mode is Mode.RUNNING and r.commanded for r in recs)
    assert np.allclose(recs[-1].reference, moved)
    assert loop._law.resets == resets              # set_reference resets it, a move does not


def test_a_moving_reference_that_is_malformed_is_refused_and_the_old_one_kept():
    loop, clock, _dev, ref = make_loop()
    loop.submit("set_reference", ref)
    run(loop, clock, 1)
    bad = MovingReference(np.full((2, 3), np.nan), L0)
    loop.submit("follow_reference", bad)
    rec = run(loop, clock, 1, start=1)[0]
    assert "moving reference refused: needs finite features" in rec.message
    assert np.allclose(rec.reference, ref) and rec.mode is Mode.IDLE
    loop.submit("follow_reference", MovingReference(ref, L0[:, :2]))
    assert "needs (2, 3) features and (2, 3) tendon lengths" in run(loop, clock, 1, 2)[0].message


def test_the_references_motion_is_fed_forward_and_a_static_reference_has_none():
    """Two loops alike, the robot at the reference: one is given the moved reference as a move,
    the other as a new static reference. The first command of the move's loop goes the further
    by the reference's own motion."""
    changes = []
    for as_move in (True, False):
        loop, clock, model = loop_at(L0)
        loop.submit("follow_reference", MovingReference(model.features_of_lengths(L0), L0))
        loop.submit("start")
        run(loop, clock, 3)
        before = loop.actuator.accepted().copy()
        moved = model.features_of_lengths(L0 + STEP)
        if as_move:
            loop.submit("follow_reference", MovingReference(moved, L0 + STEP))
        else:
            loop.submit("set_reference", moved)
        rec = run(loop, clock, 1, start=3)[0]
        assert rec.commanded
        changes.append(loop.actuator.accepted() - before)
    assert np.allclose(changes[0] - changes[1], STEP, atol=2e-4)
    assert np.max(np.abs(changes[1])) < 0.3 * np.max(np.abs(STEP))    # feedback: gain * dt
