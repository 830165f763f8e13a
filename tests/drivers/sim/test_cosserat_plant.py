"""The Cosserat plant (PyElastica): against PCC, an independent model, where PCC should hold."""

import dataclasses

import numpy as np
import pytest

from core.backbone import Backbone
from core.pcc import bend_from_arc, chain_transforms
from core.tendon_routing import TendonRouting
from core.tendons import bend_from_lengths, lengths_from_arc

pytest.importorskip("elastica")

from drivers.sim.cosserat_params import CosseratParams  # noqa: E402
from drivers.sim.cosserat_plant import CosseratPlant, eyelet_chains  # noqa: E402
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


# The tapered robot of static/robots/tapered_three_sections.toml: four tendons a section, every
# one routed from the base, each section of its own eyelet radius, length range and body.
TAPERED_ROUTING = TendonRouting(
    (0.014, 0.011, 0.008),
    tuple(np.deg2rad(a) for a in ([90, 180, 270, 0], [120, 210, 300, 30], [150, 240, 330, 60])),
    "from_base")


def tapered_params() -> SimRobotParams:
    low, high = np.array([0.09, 0.08, 0.07]), np.array([0.16, 0.14, 0.12])
    paths = TAPERED_ROUTING.path_sections()
    return SimRobotParams(
        sections=3, tendon_radius_error=0.0, actuator_time_constant_s=0.1, tendons=TAPERED_ROUTING,
        length_min_m=np.array([low[p].sum() for p in paths]).reshape(3, 4),
        length_max_m=np.array([high[p].sum() for p in paths]).reshape(3, 4),
        section_length_max_m=tuple(high), section_body_radius_m=(0.022, 0.018, 0.014))


def tapered_lengths(arcs):
    q = np.array([bend_from_arc(s, k, np.deg2rad(phi)) for s, k, phi in arcs])
    return q, TAPERED_ROUTING.lengths(q).reshape(3, 4)


def test_a_tendon_from_the_base_has_an_eyelet_on_every_node_below_its_tip_and_a_step_at_joints():
    e = 4
    first, nodes, elements, offsets, steps = eyelet_chains(TAPERED_ROUTING, e)
    assert len(first) == 13
    for t, sections in enumerate(TAPERED_ROUTING.path_sections()):
        a, b = first[t], first[t + 1]
        tip = (sections[-1] + 1) * e
        joints = len(sections) - 1                     # every joint's radii differ here
        assert b - a == tip + 1 + joints
        assert list(np.unique(nodes[a:b])) == list(range(tip + 1))
        assert elements[b - 1] == tip - 1 and np.all(elements[a:b] <= nodes[a:b])
        radii = np.linalg.norm(offsets[a:b], axis=1)
        np.testing.assert_allclose(radii[-1], TAPERED_ROUTING.radii_m[sections[-1]])
        np.testing.assert_allclose(steps[t], 0.003 * joints)
    # Routed per section, one eyelet a node of the tendon's own section, no steps.
    first, nodes, _, _, steps = eyelet_chains(TendonRouting.uniform(2, 0.02), e)
    assert list(nodes[first[4]:first[5]]) == list(range(e, 2 * e + 1)) and not steps.any()


@pytest.mark.parametrize("arcs", [
    [(0.15, 4.0, 30.0), (0.10, 6.0, 200.0), (0.09, 9.0, 300.0)],
    [(0.10, 0.0, 0.0), (0.13, 7.0, 90.0), (0.115, 3.0, 10.0)],
])
def test_placed_on_a_pcc_shape_the_tendons_paths_are_the_routed_tendon_map(arcs):
    """Through every section below their own and the radial steps at the joints (less the
    steps), the paths are the tendon map's lengths, to the eyelets' discretization: an eyelet
    turns with the element it is fixed to, half an element ahead of its node (the last one half
    an element behind), which costs a tendon d theta / e in each section it passes."""
    q, lengths = tapered_lengths(arcs)
    rod = dataclasses.replace(NO_GRAVITY, settle_s=0.0)
    world = CosseratPlant(tapered_params(), rod, start_lengths_m=lengths)
    turn = np.array(TAPERED_ROUTING.radii_m) * np.array([s * k for s, k, _ in arcs])
    tolerance = np.array([turn[p].sum() for p in TAPERED_ROUTING.path_sections()])
    tolerance = tolerance / rod.elements_per_section + 0.1e-3
    assert np.all(np.abs(world.tendon_path_m() - lengths).ravel() < tolerance)


@pytest.mark.parametrize("arcs", [
    [(0.11, 2.0, 60.0), (0.105, 2.5, 100.0), (0.10, 3.0, 140.0)],   # a twisting C
    [(0.11, 3.0, 90.0), (0.10, 3.0, 90.0), (0.09, 3.0, 90.0)],      # a plain C, fully short
])
def test_without_gravity_a_tapered_robot_routed_from_the_base_settles_on_pcc(arcs):
    """Driven there from the retracted start by twelve motors at the base, the rod takes the PCC
    shape of the routed tendon map: its tips within 2.5 mm (the joints' steps and the thinner
    tip add to test_without_gravity_the_tips_agree_with_pcc_within_2_mm's), every tendon
    pulling."""
    q, lengths = tapered_lengths(arcs)
    world = CosseratPlant(tapered_params(), NO_GRAVITY)
    world.set_setpoint(lengths)
    world.advance_to(5.0)
    np.testing.assert_allclose(world.lengths_m, lengths, atol=1e-6)     # the motors are there
    assert np.all(world.tensions_n() > 0.05), world.tensions_n()
    err_mm = np.linalg.norm(world.true_tip_poses()[:, :3, 3] - chain_transforms(q)[:, :3, 3],
                            axis=1) * 1e3
    assert np.all(err_mm < 2.5), err_mm
