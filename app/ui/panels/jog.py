"""The jog panel: hold a button to move the goal along an axis of the camera or the robot's base
(or to tilt the end effector's tangent about one), at a chosen speed; release it and the goal
stays where it is (app.ui.follow_mode: the dead-man). With Follow on and the robot running the
robot follows the goal; otherwise the goal is a preview. Only the operator jogs."""

from __future__ import annotations

import numpy as np

from app.ui.follow_mode import JOG_FRAMES, JOG_HZ, MAX_JOG_RATE_DEG_S, MAX_JOG_SPEED_MPS
from app.ui.operator_guard import operator_only
from core.amorph import Goal

AXES = {"X": np.array([1.0, 0.0, 0.0]), "Y": np.array([0.0, 1.0, 0.0]),
        "Z": np.array([0.0, 0.0, 1.0])}


class JogPanel:
    def __init__(self, gui, runtime, goal_panel):
        self.runtime = runtime
        self.goal = goal_panel
        self.buttons = {}
        self._gui = gui
        with gui.add_folder("Jog", expand_by_default=False):
            self.frame = gui.add_dropdown("Jog frame", JOG_FRAMES, initial_value="camera")
            self.speed = gui.add_slider("Jog speed (mm/s)", min=1.0,
                                        max=MAX_JOG_SPEED_MPS * 1e3, step=1.0, initial_value=10.0)
            self.rate = gui.add_slider("Tilt rate (deg/s)", min=1.0, max=MAX_JOG_RATE_DEG_S,
                                       step=1.0, initial_value=10.0)
            for name, axis in AXES.items():
                for sign in (1.0, -1.0):
                    self._button(f"Jog {'+' if sign > 0 else '-'}{name}", self.jog, sign * axis)
            for name in ("X", "Y"):
                for sign in (1.0, -1.0):
                    self._button(f"Tilt {'+' if sign > 0 else '-'}{name}", self.tilt,
                                 sign * AXES[name])

    def _button(self, label: str, action, axis) -> None:
        handle = self._gui.add_button(label, hint="hold to move; release to stop")
        handle.on_hold(operator_only(self.runtime, lambda _e: action(axis)), callback_hz=JOG_HZ)
        self.buttons[label] = handle

    def _axis_camera(self, axis) -> np.ndarray:
        return self.runtime.follow.frame_to_camera(self.frame.value) @ axis

    def jog(self, axis) -> None:
        """One hold message of a Jog button: the goal moves along the axis (jog frame)."""
        follow = self.runtime.follow
        point = follow.jog_point(self._axis_camera(axis) * float(self.speed.value) * 1e-3)
        self.goal.scene.set_gizmo_goal_camera_m(point)
        self._show(Goal(point_camera_m=tuple(point), tangent_camera=self.goal.tangent_now()))

    def tilt(self, axis) -> None:
        """One hold message of a Tilt button: the end effector's tangent turns about the axis
        (jog frame); the goal point stays."""
        follow = self.runtime.follow
        now = self.goal.tangent_now()
        tangent = follow.jog_tangent(follow.tip_tangent_camera() if now is None else now,
                                     self._axis_camera(axis),
                                     np.deg2rad(float(self.rate.value)))
        self.goal.set_tangent(tangent)
        point = follow.origin_camera_m()
        self._show(Goal(point_camera_m=tuple(point), tangent_camera=tuple(tangent)))

    def _show(self, goal: Goal) -> None:
        preview = self.goal.show(goal, None)
        sol = preview.solution
        if sol is not None and not sol.reachable:
            self.runtime.follow.jog_refused()
