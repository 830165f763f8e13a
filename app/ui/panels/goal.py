"""The goal panel: how a click becomes a goal (in the robot's plane or at a depth), the solver's
options, the 3-D gizmo, Follow, and the preview's outcome. A click on the camera image or a drag
of the gizmo solves a preview (nothing moves); a refused goal says why and leaves the old
preview. With Follow on and the robot running, each goal is its reference at once
(app.ui.follow_mode); one out of reach keeps the last and says why."""

from __future__ import annotations

import threading
import time

from app.ui.operator_guard import operator_only, tell_read_only
from core.amorph import BALANCE_MODES, Goal

PLANE_MODE, DEPTH_MODE = "robot plane (as in the paper)", "fixed depth Z"


class GoalPanel:
    def __init__(self, gui, runtime, scene):
        self.runtime = runtime
        self.scene = scene
        self.last_click_ms: float | None = None   # server-side time of the last click's preview
        self._show_lock = threading.Lock()
        with gui.add_folder("Goal"):
            self.depth_mode = gui.add_dropdown("Goal depth", [PLANE_MODE, DEPTH_MODE],
                                               initial_value=PLANE_MODE)
            self.depth_z = gui.add_number("Depth Z (m)", 0.66, min=0.05, max=5.0, step=0.005)
            self.balance = gui.add_dropdown("Balance", list(BALANCE_MODES),
                                            initial_value="curvature")
            self.use_tangent = gui.add_checkbox("Tangent constraint", False)
            self.tangent = gui.add_vector3("Tangent (camera frame)", (0.0, 1.0, 0.0), step=0.05)
            self.show_gizmo = gui.add_checkbox("Drag a 3-D goal", False,
                                               hint="Show a gizmo to drag the goal in 3-D")
            self.follow = gui.add_checkbox(
                "Follow", False, hint="While the robot runs, every goal (a click, a drag of the "
                "gizmo, a jog) becomes its reference at once: press Start once")
            self.preview_md = gui.add_markdown("Click the camera image to set a goal.")
        self.show_gizmo.on_update(lambda _e: setattr(scene.goal_gizmo, "visible",
                                                      bool(self.show_gizmo.value)))
        self.follow.on_update(self.on_follow)
        scene.image.on_click(operator_only(runtime, self.on_image_click))
        scene.goal_gizmo.on_update(operator_only(runtime, self.on_gizmo))

    def on_follow(self, event) -> None:
        on = bool(self.follow.value)
        if on == self.runtime.follow.enabled:
            return
        if not self.runtime.may_operate(getattr(event, "client_id", None)):
            self.follow.value = self.runtime.follow.enabled    # everyone's box says what holds
            tell_read_only(getattr(event, "client", None), self.runtime.operator)
            return
        self.runtime.follow.enabled = on
        self.runtime.note("Follow " + ("on" if self.follow.value else "off"))
        self.preview_md.content = (
            "**Follow on:** press Start once; then every goal moves the robot as it comes."
            if self.follow.value else "Follow off: each goal is a preview for Start.")

    def tangent_now(self):
        """The tangent constraint (3,) camera frame, or None when it is off."""
        if not self.use_tangent.value:
            return None
        return tuple(float(v) for v in self.tangent.value)

    def set_tangent(self, tangent) -> None:
        """Turn the tangent constraint on, at tangent (3,) camera frame (a Tilt jog)."""
        self.tangent.value = tuple(round(float(v), 4) for v in tangent)
        self.use_tangent.value = True

    def on_image_click(self, event) -> None:
        t0 = time.perf_counter()
        try:
            uv = self.scene.pixel_of_click(event)
            if uv is None:
                self.preview_md.content = "The click missed the camera image."
                return
            self.preview_pixel(uv)
        finally:
            self.last_click_ms = (time.perf_counter() - t0) * 1e3

    def preview_pixel(self, uv):
        """Solve and show a preview for a goal pixel (the click handler's work)."""
        if self.depth_mode.value == PLANE_MODE:
            goal = Goal(pixel=uv, plane=True, tangent_camera=self.tangent_now())
        else:
            goal = Goal(pixel=uv, depth_m=float(self.depth_z.value),
                        tangent_camera=self.tangent_now())
        return self.show(goal, uv)

    def on_gizmo(self, _event) -> None:
        self.show(Goal(point_camera_m=self.scene.gizmo_goal_camera_m(),
                       tangent_camera=self.tangent_now()), None)

    def show(self, goal: Goal, uv):
        outcome = self.runtime.set_goal(goal, uv, self.balance.value)
        if outcome.following:
            return self._show_followed(outcome)
        preview = outcome.preview
        sol = preview.solution
        if not sol.reachable:
            # An unreachable or invalid goal shows its reason and disarms the older preview;
            # the running reference is untouched.
            with self._show_lock:
                if self.runtime.preview is None:
                    self.scene.clear_preview()
            head = "No answer in time" if sol.gave_up else "Goal refused"
            self.preview_md.content = (f"**{head}:** {sol.reason}  \n"
                                       "Click another goal: Start has nothing to servo to.")
            return preview
        with self._show_lock:
            # Solves run concurrently in viser's pool: show only the preview that Start would
            # servo to, so the ghost on screen is never an older click's.
            if self.runtime.preview is not preview:
                return preview
            self.scene.show_preview(sol)
        warn = "".join(f"\n\n⚠ {w}" for w in sol.warnings)
        self.preview_md.content = (
            f"**Preview ready** (solved in {sol.solve_ms:.1f} ms, residual "
            f"{sol.residual_mm:.2f} mm). Press **Start** to servo to it.{warn}")
        return preview

    def _show_followed(self, outcome):
        preview = outcome.preview
        if outcome.overtaken:
            return preview                # a newer goal overtook it: that one is shown
        sol = preview.solution
        if not sol.reachable:
            self.preview_md.content = (f"**Out of reach, holding the last goal:** {sol.reason}")
            return preview
        with self._show_lock:
            if self.runtime.preview is preview:
                self.scene.show_preview(sol)
        self.preview_md.content = (f"**Following** (solved in {sol.solve_ms:.1f} ms, residual "
                                   f"{sol.residual_mm:.2f} mm): the robot servoes to each goal "
                                   "as it comes.")
        return preview

    def clear(self) -> None:
        self.scene.clear_preview()
        self.preview_md.content = "Goal cleared. Click the camera image to set a goal."
