"""Follow mode and jogging, without a UI.

With Follow on, a goal (a click on the image, a move of the 3-D gizmo, a jog) becomes the
reference at once while the robot runs: no preview, no Start per goal (app.control.goal_follower,
solved warm from the reference in force). While the robot does not run, a goal is a preview as
without Follow, and Start begins following from it. A goal that cannot be reached keeps the last
reachable reference and says why; nothing faults. The loop's speed limit applies as always, and
Stop works as always: it holds, and a goal that comes after it moves the reference, never the
robot, until the operator's Start.

Jogging moves the goal (or the end effector's tangent) while a button is held: viser sends a
hold message JOG_HZ times a second while the pointer is down and none after it is released, so
the goal moves only as long as messages come (the dead-man). Each message moves it by the speed
times the time since the last one, at most two periods' worth, so a stalled network or a burst of
late messages does not make it jump.
"""

from __future__ import annotations

import dataclasses
import threading
import time

import numpy as np

from app.control.goal_follower import Followed, GoalFollower
from app.control.loop import Mode
from app.ui.previews import Preview, Previews
from core.amorph import INTERACTIVE_BUDGET_MS, Goal, SolverOptions
from core.camera_model import transform_points
from core.pcc import chain_transforms, tip_positions
from core.rotations import rotvec_to_matrix

JOG_HZ = 20.0                   # hold messages a second, while a jog button is down
MAX_JOG_SPEED_MPS = 0.05
MAX_JOG_RATE_DEG_S = 45.0
JOG_FRAMES = ("camera", "base")


@dataclasses.dataclass(frozen=True)
class GoalOutcome:
    """What became of a goal: its preview (solution and goal) and whether it moved the
    reference of a running robot (following) or is a preview for Start."""

    preview: Preview
    following: bool

    @property
    def overtaken(self) -> bool:
        return self.preview.solution is None


class FollowMode:
    def __init__(self, model, thread, previews: Previews):
        """thread: the control thread (its submit and latest()); previews: the runtime's."""
        self.model = model
        self.thread = thread
        self.previews = previews
        self.enabled = False
        self.follower = GoalFollower(model, thread.submit,
                                     SolverOptions(time_budget_ms=INTERACTIVE_BUDGET_MS))
        self._jog_lock = threading.Lock()
        self._last_jog_s: float | None = None
        self._jog_goal: np.ndarray | None = None        # (3,) camera m, during a hold
        self._jog_tangent: np.ndarray | None = None     # (3,) camera, during a hold

    def live(self, start_pending: bool) -> bool:
        """Follow is on and the robot runs (or a Start is on its way): goals move it."""
        record = self.thread.latest().record
        return self.enabled and (start_pending or record is not None
                                 and record.mode is Mode.RUNNING)

    def started(self, preview: Preview) -> None:
        """The operator's Start servoes to preview: goals that follow are solved from it."""
        self.follower.restart_from(preview.solution)

    def follow(self, goal: Goal, options: SolverOptions, goal_pixel=None) -> GoalOutcome:
        """Move the running robot's reference to goal now (the module's docstring)."""
        followed: Followed = self.follower.follow(goal, options)
        sol = followed.solution
        preview = Preview(sol, goal_pixel, None if sol is None else sol.goal_camera_m)
        if followed.sent:
            # The preview is the reference in force: a Start after a Stop resumes to it.
            preview = self.previews.adopt(sol, goal_pixel)
        return GoalOutcome(preview, True)

    # ------------------------------------------------------------------ jogging

    def _hold_step_s(self) -> tuple[float, bool]:
        """(the time this hold message stands for, whether it starts a hold): since the last
        one, at most two periods; the first of a hold one period. Under _jog_lock."""
        now = time.monotonic()
        last, self._last_jog_s = self._last_jog_s, now
        if last is None or now - last > 2.0 / JOG_HZ:
            return 1.0 / JOG_HZ, True
        return now - last, False

    def jog_point(self, velocity_camera_mps) -> np.ndarray:
        """The goal point (3,) camera m after one hold message moving it at velocity (3,).
        Held messages handled side by side in viser's pool each add their step."""
        with self._jog_lock:
            dt, starts = self._hold_step_s()
            if starts or self._jog_goal is None:
                self._jog_goal = self.origin_camera_m()
            self._jog_goal = self._jog_goal + np.asarray(velocity_camera_mps, float) * dt
            return self._jog_goal.copy()

    def jog_tangent(self, tangent_now, axis_camera, rate_rad_s: float) -> np.ndarray:
        """The end effector's tangent (3,) after one hold message turning tangent_now about
        axis_camera at rate_rad_s."""
        with self._jog_lock:
            dt, starts = self._hold_step_s()
            if starts or self._jog_tangent is None:
                self._jog_tangent = np.asarray(tangent_now, float)
            self._jog_tangent = self.turned(self._jog_tangent, axis_camera, rate_rad_s * dt)
            return self._jog_tangent.copy()

    def jog_refused(self) -> None:
        """A jogged goal out of reach: the next message starts again from the last reached,
        so that jogging back moves the robot at once."""
        with self._jog_lock:
            self._jog_goal = self._jog_tangent = None

    def origin_camera_m(self) -> np.ndarray:
        """Where a jog moves the goal from: the preview's goal (while following, the last goal
        reached: follow() makes it the preview), else the estimated end effector."""
        preview = self.previews.current
        if preview is not None and preview.goal_camera_m is not None:
            return np.asarray(preview.goal_camera_m, float)
        return transform_points(self.model.cam_T_base, tip_positions(self._bend())[-1])

    def tip_tangent_camera(self) -> np.ndarray:
        """(3,) the end effector's axis in the camera frame, at the reference in force (or the
        estimate)."""
        preview = self.previews.current
        bend = preview.solution.bend if preview is not None else self._bend()
        return self.model.cam_R_base @ chain_transforms(bend)[-1][:3, 2]

    def frame_to_camera(self, frame: str) -> np.ndarray:
        """(3, 3) the rotation from the jog frame's axes to the camera's."""
        return np.eye(3) if frame == "camera" else self.model.cam_R_base

    @staticmethod
    def turned(tangent, axis_camera, angle_rad: float) -> np.ndarray:
        """tangent (3,) turned about axis_camera (3,) by angle_rad, unit length."""
        axis = np.asarray(axis_camera, float)
        turned = rotvec_to_matrix(axis / np.linalg.norm(axis) * angle_rad) @ np.asarray(
            tangent, float)
        return turned / np.linalg.norm(turned)

    def _bend(self) -> np.ndarray:
        record = self.thread.latest().record
        return self.model.retracted_bend() if record is None else record.estimated_bend
