"""Take control, Start, Stop, Clear goal. Start is enabled only when there is a preview to servo
to and the robot is not already running; only the operating client may press it. Stop is
never disabled and works for every client (Stop always wins)."""

from __future__ import annotations

from app.control.loop import Mode
from app.ui.operator_guard import operator_only


class ControlPanel:
    def __init__(self, gui, runtime, goal_panel, task_panel_stop):
        self.runtime = runtime
        self.goal = goal_panel
        self._task_stop = task_panel_stop
        with gui.add_folder("Control"):
            self.take_button = gui.add_button("Take control")
            self.start_button = gui.add_button("Start", color="green", disabled=True)
            self.stop_button = gui.add_button("Stop", color="red")
            self.clear_button = gui.add_button("Clear goal", disabled=True)
            # Servos whose hardware error latched (overload at a tendon's stop, a jammed
            # section) are rebooted and set up again: only while the robot holds or faulted.
            self.recover_button = gui.add_button("Recover", disabled=True,
                                                 hint="reboot servos whose hardware error "
                                                      "latched, restore their turns")
        self.take_button.on_click(self.take_control)
        self.start_button.on_click(operator_only(runtime, lambda _e: self.start()))
        self.stop_button.on_click(lambda _e: self.stop())
        self.clear_button.on_click(operator_only(runtime, lambda _e: self.clear()))
        self.recover_button.on_click(operator_only(runtime, lambda _e: runtime.recover()))

    def take_control(self, event) -> None:
        refused = self.runtime.take_control(event.client_id)
        if event.client is not None:
            if refused:
                event.client.add_notification("Not taken", refused, color="yellow")
            else:
                event.client.add_notification("You operate", "The other clients are "
                                              "read-only.", color="green",
                                              auto_close_seconds=3.0)

    def start(self) -> None:
        refused = self.runtime.start()
        if refused:
            self.goal.preview_md.content = refused

    def stop(self) -> None:
        failed = self.runtime.stop()
        self._task_stop()
        if failed:
            self.goal.preview_md.content = (f"**Stopped (commands refused), but the hold is "
                                            f"not confirmed:** {failed}")

    def clear(self) -> None:
        self.runtime.clear_goal()
        self.goal.clear()

    def refresh(self, mode: Mode) -> None:
        """Buttons enabled by the mode (set only when they change: each set is a message)."""
        has_preview = self.runtime.preview is not None
        start_disabled = not has_preview or mode is Mode.RUNNING
        if self.start_button.disabled != start_disabled:
            self.start_button.disabled = start_disabled
        if self.clear_button.disabled == has_preview:
            self.clear_button.disabled = not has_preview
        recover_disabled = mode not in (Mode.HOLDING, Mode.FAULT)
        if self.recover_button.disabled != recover_disabled:
            self.recover_button.disabled = recover_disabled
