"""The Cosserat plant (PyElastica): against PCC, an independent model, where PCC should hold."""

import dataclasses

import numpy as np
import pytest

from core.backbone import Backbone
from core.pcc import chain_transforms
from core.tendons import bend_from_lengths, lengths_from_arc

pytest.importorskip("elastica")

from drivers.sim.cosserat_params import CosseratParams  # noqa: E402
from drivers.sim.cosserat_plant import CosseratPlant  # noqa: E402
from drivers.sim.pcc_plant import SimRobotParams  # noqa: E402

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock

IDEAL = SimRobotParams(sections=2, tendon_radius_error=0.0, actuator_time_constant_s=0.1)
NO_GRAVITY = CosseratParams(gravity_mps2=0.0)


def arcs_lengths(arcs, radius_m=0.02):
    return np.vstack([lengths_from_arc(s, k, np.deg2rad(phi), radius_m) for s, k, phi in arcs])


def pcc_tips(lengths_m, radius_m=0.02):
    return chain_transforms(bend_from_lengths(lengths_m, radius_m))[:, :3, 3]


@pytest.mark.parametrize("arcs", [
    [(0.14, 6.0, 30.0), (0.12, 8.0, 200.0)],          # an S in 3-D
    [(0.11, 10.0, 90.0), (0.16, 3.0, 330.0)],         # short and bent under long and straight
])
def test_without_gravity_the_tips_agree_with_pcc_within_2_mm(arcs):
    """Driven there by the motors from the retracted start, the rod settles where PCC puts the
    tips for the same tendon lengths; every tendon pulls (the shape is reachable)."""
    world = CosseratPlant(IDEAL, NO_GRAVITY)
    lengths = arcs_lengths(arcs)
    world.set_setpoint(lengths)
    world.advance_to(7.0)
    np.testing.assert_allclose(world.lengths_m, lengths, atol=1e-9)
    assert np.all(world.tensions_n() > 0.05)
    err_mm = np.linalg.norm(world.true_tip_poses()[:, :3, 3] - pcc_tips(lengths), axis=1) * 1e3
    assert np.all(err_mm < 2.0), err_mm
    # The tip frames turn as the arcs do.
    pcc_rot = chain_transforms(bend_from_lengths(lengths, 0.02))[:, :3, :3]
    cos_angle = (np.einsum("kij,kij->k", pcc_rot, world.true_tip_poses()[:, :3, :3]) - 1) / 2
    assert np.all(np.rad2deg(np.arccos(np.clip(cos_angle, -1, 1))) < 1.0)


def test_paid_out_tendons_leave_the_rod_at_its_rest_length():
    """Motors at their longest stop (the rest length): the tendons no longer pull, the rod
    springs open and straight."""
    world = CosseratPlant(IDEAL, NO_GRAVITY)
    world.set_setpoint(np.full((2, 3), IDEAL.length_max_m))
    world.advance_to(8.0)
    assert np.all(world.tensions_n() < 1e-3)
    tip = world.true_tip_poses()[-1, :3, 3]
    np.testing.assert_allclose(tip, [0.0, 0.0, 2 * IDEAL.length_max_m], atol=1e-3)


def test_bending_at_full_length_is_out_of_reach():
    """The tension that bends a section also shortens it: at 0.19 m and bent, the long tendon
    goes slack and the section is neither as long nor as bent as PCC says."""
    world = CosseratPlant(dataclasses.replace(IDEAL, sections=1), NO_GRAVITY)
    lengths = arcs_lengths([(0.19, 4.0, 90.0)])
    world.set_setpoint(lengths)
    world.advance_to(8.0)
    assert np.min(world.tensions_n()) == 0.0
    err_mm = np.linalg.norm(world.true_tip_poses()[0, :3, 3] - pcc_tips(lengths)[0]) * 1e3
    assert err_mm > 5.0


def test_gravity_sags_a_bent_robot():
    lengths = arcs_lengths([(0.14, 6.0, 0.0), (0.14, 6.0, 0.0)])
    tips = []
    for g in (0.0, 9.81):
        world = CosseratPlant(IDEAL, CosseratParams(gravity_mps2=g), start_lengths_m=lengths)
        world.advance_to(2.0)
        tips.append(world.true_tip_poses()[-1, :3, 3])
    # The robot bends towards +x; its weight pulls the tip down (+z), towards the vertical.
    assert tips[1][2] > tips[0][2] + 1e-3 and tips[1][0] < tips[0][0] - 1e-3


def test_the_plant_interface_motors_hold_and_backbone():
    world = CosseratPlant(IDEAL, NO_GRAVITY)
    world.set_setpoint(np.full((2, 3), 0.12))
    world.advance_to(0.5)
    moved = world.lengths_m - IDEAL.length_min_m
    # The motors' speed limit holds, and they stop where the setpoint is.
    assert np.all(moved <= IDEAL.max_tendon_speed_mps * 0.5 + 1e-9) and np.all(moved > 0)
    with world.lock:
        world.set_setpoint(world.lengths_m.copy())
    held = world.lengths_m.copy()
    world.advance_to(1.0)
    np.testing.assert_allclose(world.lengths_m, held)
    bb = world.backbone(0.008)
    assert isinstance(bb, Backbone) and bb.tip_poses.shape == (2, 4, 4)
    assert np.max(np.diff(bb.arc_length_m())) <= 0.008 + 1e-12
    np.testing.assert_allclose(bb.points_m[-1], world.true_tip_poses()[-1, :3, 3], atol=1e-12)
    world.reset()
    assert world.time_s == 1.0 and np.all(world.lengths_m == IDEAL.length_min_m)


def test_the_default_physics_is_used_when_none_is_given():
    world = CosseratPlant(dataclasses.replace(IDEAL, sections=1))
    assert world.rod == CosseratParams() and world.true_tip_poses().shape == (1, 4, 4)
