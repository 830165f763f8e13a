"""The simulated world the tasks act on: a table, stacking cups, a measuring cup with rice and a
pot, a drawer with a handle on a prismatic joint, and the gripper at the end effector.

Kinematic rules, no dynamics (the world is judged by where things end up):
- Closing the gripper within capture_m of an object's grasp point attaches it: it then keeps its
  pose relative to the gripper. Opening releases it: it drops straight down and comes to rest
  upright inside the cup below it (if it fits through that cup's opening) or on the table.
- A grasped drawer handle moves the drawer along its axis only, within its travel.
- A held measuring cup tilted past pour_tilt_deg from upright with its spout above the pot's
  opening empties into the pot at pour_rate per second; rice poured elsewhere is spilled.
Coordinates: the robot base frame (z down, the robot's axis); metres.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import trimesh


@dataclass
class Cup:
    name: str
    position_m: np.ndarray          # centre of the bottom, base frame
    radius_top_m: float
    radius_bottom_m: float
    height_m: float
    color_bgr: tuple = (200, 60, 40)
    up_m: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -1.0]))
    rice: float = 0.0               # fraction of a full measuring cup of rice inside
    kind: str = "cup"               # "cup" | "measuring_cup" | "pot"
    movable: bool = True

    def rim_centre(self) -> np.ndarray:
        return self.position_m + self.up_m * self.height_m

    def grasp_point(self) -> np.ndarray:
        """Where the gripper holds it: the rim, on the axis."""
        return self.rim_centre()

    def mesh(self) -> trimesh.Trimesh:
        """The cup in the base frame: an open truncated cone with a bottom, as trimesh builds a
        surface of revolution."""
        profile = np.array([[0.0, 0.0], [self.radius_bottom_m, 0.0],
                            [self.radius_top_m, self.height_m]])
        mesh = trimesh.creation.revolve(profile, sections=24)   # about +z, from z = 0 up
        pose = np.eye(4)
        up = self.up_m / np.linalg.norm(self.up_m)
        a = np.cross(up, [1.0, 0.0, 0.0] if abs(up[0]) < 0.9 else [0.0, 1.0, 0.0])
        a /= np.linalg.norm(a)
        pose[:3, :3] = np.stack([a, np.cross(up, a), up], axis=1)
        pose[:3, 3] = self.position_m
        mesh.apply_transform(pose)
        return mesh


@dataclass
class Drawer:
    name: str
    closed_handle_m: np.ndarray     # handle position with the drawer shut
    axis: np.ndarray                # unit direction in which it opens
    travel_m: float
    front_size_m: tuple = (0.16, 0.06)   # width, height of the drawer front
    opening_m: float = 0.0

    def grasp_point(self) -> np.ndarray:
        return self.closed_handle_m + self.axis * self.opening_m

    def meshes(self) -> tuple[trimesh.Trimesh, trimesh.Trimesh]:
        """The cabinet (fixed) and the drawer with its handle (moving), in the base frame."""
        w, h = self.front_size_m
        side = np.cross(self.axis, [0.0, 0.0, 1.0])
        side /= max(np.linalg.norm(side), 1e-9)
        frame = np.eye(4)
        frame[:3, :3] = np.stack([side, np.cross([0.0, 0.0, 1.0], side), [0.0, 0.0, 1.0]], 1)

        def box(extent_along_axis, centre):
            m = trimesh.creation.box(extents=[w, extent_along_axis, h])
            t = frame.copy()
            t[:3, 3] = centre
            m.apply_transform(t)
            return m

        below = np.array([0.0, 0.0, 0.006 + h / 2])
        cabinet = box(0.15, self.closed_handle_m + below - self.axis * (0.02 + 0.075))
        depth = 0.01 + self.opening_m
        drawer = box(depth, self.grasp_point() + below - self.axis * (0.01 + depth / 2))
        handle = trimesh.creation.box(extents=[0.06, 0.012, 0.01])
        t = frame.copy()
        t[:3, 3] = self.grasp_point()
        handle.apply_transform(t)
        return cabinet, trimesh.util.concatenate([drawer, handle])


@dataclass
class WorldParams:
    table_z_m: float = 0.40         # table top, below the base
    capture_m: float = 0.012        # how close the gripper must be to a grasp point
    gripper_length_m: float = 0.03  # gripper point beyond the end-effector tip, along its axis
    nest_depth_m: float = 0.012     # a nested cup's bottom sits this far above the one below
    pour_tilt_deg: float = 70.0
    pour_rate_per_s: float = 0.5


class TaskObjects:
    """The objects and the gripper. step(ee_pose, dt) after the robot moved; grip(closed)."""

    def __init__(self, params: WorldParams, cups=(), drawers=()):
        self.params = params
        self.cups: list[Cup] = [dataclasses.replace(c, position_m=np.array(c.position_m, float),
                                                    up_m=np.array(c.up_m, float)) for c in cups]
        self.drawers: list[Drawer] = [dataclasses.replace(
            d, closed_handle_m=np.array(d.closed_handle_m, float),
            axis=np.asarray(d.axis, float) / np.linalg.norm(d.axis)) for d in drawers]
        self.gripper_closed = False
        self.held: Cup | Drawer | None = None
        self._held_offset: np.ndarray | None = None     # gripper_T_object at grasp (cups)
        self._drawer_start: tuple[float, float] | None = None
        self.spilled = 0.0
        self.gripper_pose = np.eye(4)

    # ------------------------------------------------------------------ queries

    def cup(self, name: str) -> Cup:
        return next(c for c in self.cups if c.name == name)

    def drawer(self, name: str) -> Drawer:
        return next(d for d in self.drawers if d.name == name)

    def gripper_point(self) -> np.ndarray:
        return self.gripper_pose[:3, 3]

    def is_inside(self, inner: str, outer: str) -> bool:
        """inner rests inside outer: its axis within outer's opening, its bottom within outer."""
        a, b = self.cup(inner), self.cup(outer)
        if a is self.held:
            return False
        lateral = np.linalg.norm((a.position_m - b.position_m)[:2])
        below_rim = a.position_m[2] <= b.position_m[2] + 1e-9 and \
            a.position_m[2] > b.rim_centre()[2]
        return bool(lateral < b.radius_top_m - a.radius_bottom_m + 1e-9 and below_rim)

    # ------------------------------------------------------------------ actions

    def set_gripper_pose(self, base_T_ee: np.ndarray) -> None:
        pose = np.array(base_T_ee, float)
        pose[:3, 3] = pose[:3, 3] + pose[:3, 2] * self.params.gripper_length_m
        self.gripper_pose = pose

    def grip(self, closed: bool) -> str:
        """Close or open the gripper; returns what happened, in words."""
        if closed and not self.gripper_closed:
            self.gripper_closed = True
            target = self._nearest_graspable()
            if target is None:
                return "closed on nothing"
            self.held = target
            if isinstance(target, Cup):
                obj = np.eye(4)
                obj[:3, 3] = target.position_m
                obj[:3, 2] = -target.up_m
                self._held_offset = np.linalg.inv(self.gripper_pose) @ obj
            else:
                self._drawer_start = (target.opening_m,
                                      float(self.gripper_point() @ target.axis))
            return f"grasped {target.name}"
        if not closed and self.gripper_closed:
            self.gripper_closed = False
            released, self.held = self.held, None
            if isinstance(released, Cup):
                self._drop(released)
                return f"released {released.name}"
            return "opened" if released is None else f"let go of {released.name}"
        return "no change"

    def _nearest_graspable(self):
        p = self.gripper_point()
        best, best_d = None, self.params.capture_m
        for obj in [c for c in self.cups if c.movable] + self.drawers:
            d = float(np.linalg.norm(obj.grasp_point() - p))
            if d <= best_d and not self._has_cup_inside(obj):
                best, best_d = obj, d
        return best

    def _has_cup_inside(self, obj) -> bool:
        """A cup with another nested in it cannot be taken: the inner one's rim is on top."""
        return isinstance(obj, Cup) and any(
            c is not obj and self.is_inside(c.name, obj.name) for c in self.cups)

    def step(self, base_T_ee: np.ndarray, dt_s: float) -> None:
        """Move what the gripper holds with it, and pour."""
        self.set_gripper_pose(base_T_ee)
        held = self.held
        if isinstance(held, Cup):
            obj = self.gripper_pose @ self._held_offset
            held.position_m = obj[:3, 3].copy()
            held.up_m = -obj[:3, 2]
            if held.kind == "measuring_cup" and held.rice > 0:
                self._pour(held, dt_s)
        elif isinstance(held, Drawer):
            start_opening, start_proj = self._drawer_start
            moved = float(self.gripper_point() @ held.axis) - start_proj
            held.opening_m = float(np.clip(start_opening + moved, 0.0, held.travel_m))

    def _pour(self, cup: Cup, dt_s: float) -> None:
        tilt = np.degrees(np.arccos(np.clip(-cup.up_m[2], -1, 1)))
        if tilt < self.params.pour_tilt_deg:
            return
        amount = min(cup.rice, self.params.pour_rate_per_s * dt_s)
        cup.rice -= amount
        spout = cup.rim_centre()
        for pot in (c for c in self.cups if c.kind == "pot"):
            lateral = np.linalg.norm((spout - pot.position_m)[:2])
            if lateral < pot.radius_top_m and spout[2] < pot.rim_centre()[2]:
                pot.rice += amount
                return
        self.spilled += amount

    def _drop(self, cup: Cup) -> None:
        """Falls straight down, upright, into the innermost cup below that it fits, or onto
        the table."""
        cup.up_m = np.array([0.0, 0.0, -1.0])
        resting_z = self.params.table_z_m
        for other in self.cups:
            if other is cup or other.kind == "pot":
                continue
            lateral = np.linalg.norm((cup.position_m - other.position_m)[:2])
            fits = cup.radius_bottom_m < other.radius_top_m and \
                lateral < other.radius_top_m - cup.radius_bottom_m
            if fits and cup.position_m[2] < other.position_m[2]:
                resting_z = min(resting_z, other.position_m[2] - self.params.nest_depth_m)
        cup.position_m = np.array([cup.position_m[0], cup.position_m[1], resting_z])
