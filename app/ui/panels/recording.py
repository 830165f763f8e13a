"""Recording a run from the app to a folder, in the experiment runner's formats."""

from __future__ import annotations

from app.config import ConfigError
from app.ui.operator_guard import operator_only, tell_read_only


class RecordingPanel:
    def __init__(self, gui, runtime):
        self.runtime = runtime
        with gui.add_folder("Recording", expand_by_default=False):
            self.folder = gui.add_text("Folder", "runs/recording")
            self.button = gui.add_button("Record")
            self.lerobot = gui.add_checkbox("Also as a LeRobot dataset",
                                            runtime.recorder.lerobot)
            self.markdown = gui.add_markdown("Not recording.")
        self.button.on_click(operator_only(runtime, lambda _e: self.toggle()))
        self.lerobot.on_update(self._on_lerobot)

    def _on_lerobot(self, event) -> None:
        """The operator's choice is taken; anyone else's is undone (and told who operates)."""
        if self.runtime.may_operate(getattr(event, "client_id", None)):
            self.runtime.recorder.lerobot = bool(self.lerobot.value)
            return
        tell_read_only(getattr(event, "client", None), self.runtime.operator)
        self.lerobot.value = self.runtime.recorder.lerobot

    def toggle(self) -> dict | None:
        """Start recording, or stop and write it; returns the metrics on stop."""
        if self.runtime.recording is None:
            try:
                folder = self.runtime.start_recording(self.folder.value)
            except ConfigError as exc:
                self.markdown.content = f"**Not recording:** {exc}"
                return None
            self.button.label = "Stop recording"
            self.markdown.content = f"Recording to `{folder}` ..."
            return None
        folder, metrics = self.runtime.stop_recording()
        self.button.label = "Record"
        if metrics is None:
            self.markdown.content = f"Saved `{folder}` (no servo run in it)."
        else:
            ss = metrics["steady_state"]
            self.markdown.content = (
                f"Saved `{folder}`: {metrics['cycles']} cycles, end effector "
                f"{ss['task_px']:.1f} px / {ss['task_mm']:.1f} mm at the end.")
        note = self.runtime.recorder.dataset_note
        if note:
            self.markdown.content += f" {note}."
        return metrics
