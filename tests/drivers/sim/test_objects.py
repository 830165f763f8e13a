"""The object world's rules: grasp, carry, release into a cup or onto the table, drawer, pour."""

import numpy as np
import pytest

from drivers.sim.objects import Cup, Drawer, TaskObjects, WorldParams

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock


def ee_pose_at(gripper_point, axis=(0.0, 0.0, 1.0), length=0.03):
    """An end-effector pose whose gripper point is at gripper_point, pointing along axis."""
    z = np.asarray(axis, float) / np.linalg.norm(axis)
    x = np.cross([0.0, 1.0, 0.0], z)
    x = x / np.linalg.norm(x) if np.linalg.norm(x) > 1e-9 else np.array([1.0, 0, 0])
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    pose[:3, 3] = np.asarray(gripper_point, float) - z * length
    return pose


def cups_world():
    p = WorldParams(table_z_m=0.4)
    cups = [Cup("blue", [0.09, 0, 0.4], 0.040, 0.032, 0.075),
            Cup("red", [-0.09, 0, 0.4], 0.034, 0.027, 0.065),
            Cup("orange", [-0.03, 0, 0.4], 0.029, 0.023, 0.055)]
    return TaskObjects(p, cups)


def test_grasp_carry_and_nest():
    w = cups_world()
    red_rim = w.cup("red").rim_centre()
    w.set_gripper_pose(ee_pose_at(red_rim + [0.005, 0, 0]))
    assert w.grip(True) == "grasped red"
    # Carry it over the blue cup, 3 cm above its rim.
    above_blue = w.cup("blue").rim_centre() + [0, 0, -0.03 - 0.065]
    w.step(ee_pose_at(above_blue + [0.005, 0, 0]), 0.1)
    np.testing.assert_allclose(w.cup("red").position_m[:2], w.cup("blue").position_m[:2])
    assert w.grip(False) == "released red"
    assert w.is_inside("red", "blue")
    np.testing.assert_allclose(w.cup("red").position_m[2], 0.4 - 0.012)
    # The blue cup cannot be taken out from under the red one.
    w.set_gripper_pose(ee_pose_at(w.cup("blue").rim_centre()))
    assert w.grip(True) in ("closed on nothing", "grasped red")


def test_release_off_target_lands_on_the_table_and_far_grasp_misses():
    w = cups_world()
    w.set_gripper_pose(ee_pose_at(w.cup("orange").rim_centre() + [0.03, 0, 0]))
    assert w.grip(True) == "closed on nothing"
    w.grip(False)
    w.set_gripper_pose(ee_pose_at(w.cup("orange").rim_centre()))
    w.grip(True)
    w.step(ee_pose_at([0.0, 0.06, 0.25]), 0.1)
    w.grip(False)
    np.testing.assert_allclose(w.cup("orange").position_m, [0.0, 0.06, 0.4])
    assert not w.is_inside("orange", "red")


def test_drawer_moves_along_its_axis_only_within_travel():
    d = Drawer("drawer", [0.0, 0.2, 0.35], [0.0, -1.0, 0.0], 0.12)
    w = TaskObjects(WorldParams(), drawers=[d])
    w.set_gripper_pose(ee_pose_at([0.0, 0.2, 0.35]))
    assert w.grip(True) == "grasped drawer"
    w.step(ee_pose_at([0.05, 0.15, 0.30]), 0.1)        # off-axis motion: only the axis counts
    assert abs(w.drawer("drawer").opening_m - 0.05) < 1e-12
    w.step(ee_pose_at([0.0, -0.2, 0.35]), 0.1)
    assert w.drawer("drawer").opening_m == 0.12          # the end of its travel
    w.grip(False)
    w.step(ee_pose_at([0.0, 0.3, 0.35]), 0.1)
    assert w.drawer("drawer").opening_m == 0.12


def test_pouring_needs_tilt_over_the_pot():
    w = TaskObjects(WorldParams(), cups=[
        Cup("measuring", [0.0, 0.0, 0.4], 0.03, 0.025, 0.06, kind="measuring_cup", rice=1.0),
        Cup("pot", [0.10, 0.0, 0.4], 0.07, 0.06, 0.08, kind="pot", movable=False)])
    w.set_gripper_pose(ee_pose_at(w.cup("measuring").rim_centre()))
    w.grip(True)
    w.step(ee_pose_at([0.10, 0.0, 0.25]), 1.0)            # over the pot, upright: nothing
    assert w.cup("measuring").rice == 1.0
    # Tilted 80 degrees from upright over the pot: rice flows into the pot.
    tilt = np.deg2rad(80)
    axis = [np.sin(tilt), 0.0, np.cos(tilt)]
    for _ in range(30):
        w.step(ee_pose_at([0.10, 0.0, 0.26], axis), 0.1)   # held at the rim: rim over the pot
    assert w.cup("pot").rice > 0.99 and w.spilled == 0.0
    assert w.cup("measuring").rice < 0.01


def test_object_meshes_are_where_the_objects_are():
    w = cups_world()
    m = w.cup("red").mesh()
    np.testing.assert_allclose(m.bounds[0][:2], [-0.09 - 0.034, -0.034], atol=2e-3)
    assert abs(m.bounds[0][2] - (0.4 - 0.065)) < 1e-9 and abs(m.bounds[1][2] - 0.4) < 1e-9
    d = TaskObjects(WorldParams(), drawers=[
        Drawer("drawer", [0.13, 0.0, 0.46], [-1.0, 0.0, 0.0], 0.10)]).drawer("drawer")
    cabinet, drawer = d.meshes()
    d.opening_m = 0.1
    _, opened = d.meshes()
    assert opened.bounds[0][0] < drawer.bounds[0][0] - 0.099
    np.testing.assert_allclose(cabinet.bounds, d.meshes()[0].bounds)
