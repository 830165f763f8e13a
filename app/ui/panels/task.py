"""The app's task panel: build a waypoint sequence from previewed references (each with a gripper
action), reorder and delete, save and load, and run, pause, step or abort it. The sequencing is
app.tasks.sequencer, the same state machine the headless task runner uses, fed from the control
thread after every cycle.
"""

from __future__ import annotations

import functools
import threading

import numpy as np

from app.config import ConfigError
from app.tasks.runner import (
    check_waypoints,
    task_events,
    task_steps,
    waypoint_reference,
    waypoint_scene,
)
from app.tasks.sequencer import Step, TaskSequencer, TaskState
from app.tasks.task_file import ACTIONS, load_task
from app.ui.operator_guard import operator_only


class TaskPanel:
    def __init__(self, runtime, gui, task=None):
        self.runtime = runtime   # app.ui.runtime.OperatorRuntime
        self._lock = threading.Lock()
        # Every goal is solved now, once (check_waypoints): the control thread only servoes.
        self.steps: list[Step] = (task_steps(task, check_waypoints(task, runtime.model))
                                  if task is not None else [])
        self.sequencer: TaskSequencer | None = None
        self._task_events = lambda _record: None     # the sequence's account (task_events)
        with gui.add_folder("Task"):
            self.list_md = gui.add_markdown("")
            self.action = gui.add_dropdown("Action", list(ACTIONS), initial_value="none")
            self.wait_s = gui.add_number("Wait (s)", 0.5, min=0.0, max=60.0, step=0.1)
            self.add_button = gui.add_button("Add waypoint")
            self.pick = gui.add_number("Waypoint #", 1, min=1, max=99, step=1)
            self.up_button = gui.add_button("Move up")
            self.delete_button = gui.add_button("Delete")
            self.run_button = gui.add_button("Run task", color="green")
            self.pause_button = gui.add_button("Pause")
            self.step_button = gui.add_button("Step")
            self.abort_button = gui.add_button("Abort", color="red")
            self.file = gui.add_text("Task file", "runs/task.toml")
            self.save_button = gui.add_button("Save")
            self.load_button = gui.add_button("Load")
            self.progress_md = gui.add_markdown("")
        guard = functools.partial(operator_only, runtime)
        self.add_button.on_click(guard(lambda _e: self.add_waypoint()))
        self.up_button.on_click(guard(lambda _e: self.move_up(int(self.pick.value) - 1)))
        self.delete_button.on_click(guard(lambda _e: self.delete(int(self.pick.value) - 1)))
        self.run_button.on_click(guard(lambda _e: self.run()))
        # Pause and Abort stop the robot: like Stop, everyone may press them, and they hold it
        # out of band at once.
        self.pause_button.on_click(lambda _e: self.pause())
        self.step_button.on_click(guard(lambda _e: self.run(step_only=True)))
        self.abort_button.on_click(lambda _e: self.abort())
        self.save_button.on_click(guard(lambda _e: self.save(self.file.value)))
        self.load_button.on_click(guard(lambda _e: self.load(self.file.value)))
        self.refresh()

    # -------------------------------------------------------------- building the sequence

    def add_waypoint(self) -> bool:
        if self._refuse_edit():
            return False
        preview = self.runtime.preview
        if preview is None:
            self.progress_md.content = "Set a goal first: the waypoint is the previewed shape."
            return False
        c = self.runtime.cfg.controller
        step = Step(f"waypoint {len(self.steps) + 1}", preview.solution.features.copy(),
                    c.settle_threshold_px, c.settle_threshold_mm, 30.0, self.action.value,
                    float(self.wait_s.value),
                    payload={"lengths": preview.solution.tendon_lengths_m})
        with self._lock:
            self.steps.append(step)
            self.sequencer = None
        self.refresh()
        return True

    def move_up(self, i: int) -> None:
        if self._refuse_edit():
            return
        with self._lock:
            if 0 < i < len(self.steps):
                self.steps[i - 1], self.steps[i] = self.steps[i], self.steps[i - 1]
                self.sequencer = None
        self.refresh()

    def delete(self, i: int) -> None:
        if self._refuse_edit():
            return
        with self._lock:
            if 0 <= i < len(self.steps):
                del self.steps[i]
                self.sequencer = None
        self.refresh()

    def running(self) -> bool:
        seq = self.sequencer
        return seq is not None and seq.state is TaskState.RUNNING

    def _refuse_edit(self) -> bool:
        """The waypoints of a running task are not edited (its sequencer walks them)."""
        if not self.running():
            return False
        self.progress_md.content = ("**The task is running:** pause or abort it before "
                                    "changing its waypoints.")
        return True

    def save(self, path: str) -> None:
        """A task file whose waypoints are the exact shapes (tendon lengths) of the previews."""
        lines = ['name = "built in the app"', ""]
        for step in self.steps:
            lengths = self._lengths_of(step)
            if lengths is None:
                self.progress_md.content = f"{step.name} has no shape to save"
                return
            rows = ", ".join("[" + ", ".join(repr(float(v)) for v in row) + "]" for row in lengths)
            lines += ["[[waypoint]]", f'name = "{step.name}"', f"tendon_lengths_m = [{rows}]",
                      f"threshold_px = {step.threshold_px}", f"threshold_mm = {step.threshold_mm}",
                      f"timeout_s = {step.timeout_s}", f'action = "{step.action}"',
                      f"wait_s = {step.wait_s}", ""]
        try:
            out = self.runtime.writable_path(path)
        except ConfigError as exc:
            self.progress_md.content = f"**Not saved:** {exc}"
            return
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text("\n".join(lines))
        self.progress_md.content = f"Saved {len(self.steps)} waypoints to `{out}`."

    def load(self, path: str) -> None:
        if self._refuse_edit():
            return
        try:
            task = load_task(path)
            references = check_waypoints(task, self.runtime.model)
        except ConfigError as exc:
            self.progress_md.content = f"**Not loaded:** {exc}"
            return
        with self._lock:
            self.steps = task_steps(task, references)
            self.sequencer = None
        self.refresh()

    def _lengths_of(self, step: Step):
        if isinstance(step.payload, dict):
            return np.asarray(step.payload["lengths"])
        wp = step.payload
        if wp is not None and wp.tendon_lengths_m is not None:
            return np.asarray(wp.tendon_lengths_m)
        return None

    # -------------------------------------------------------------- running

    def run(self, step_only: bool = False) -> None:
        with self._lock:
            if not self.steps:
                self.progress_md.content = "Add waypoints first."
                return
            if self.sequencer is None or self.sequencer.state in (TaskState.DONE,
                                                                  TaskState.FAILED):
                self.sequencer = TaskSequencer(self.steps, self.runtime.thread,
                                               self.runtime.gripper, resolve=self._resolve)
                # The sequence's own account into a recording's run.mcap.
                self._task_events = task_events(self.sequencer, _RecordingEvents(self.runtime),
                                               self._scene_of)
            seq = self.sequencer
        self.runtime.note("Step" if step_only else "Run task")
        self._in_loop(seq.step_once if step_only else seq.run)

    def _resolve(self, step: Step, bend):
        if isinstance(step.payload, dict) or step.payload is None:
            return step.reference
        return waypoint_reference(step.payload, self.runtime.model, bend)

    def _scene_of(self, step) -> tuple:
        """A step's shape or goal for the records: a waypoint added from a preview holds its
        tendon lengths; one loaded from a task file is its WaypointSpec."""
        model = self.runtime.model
        if step.payload is None:
            return None, None
        if isinstance(step.payload, dict):
            return model.bend_from_lengths(step.payload["lengths"]), None
        return waypoint_scene(step.payload, model)

    def _in_loop(self, fn) -> None:
        """The sequencer changes only on the control thread, which also runs its on_cycle:
        the operator's actions reach it there, before the next cycle."""
        self.runtime.thread.call_in_loop(fn)
        self.refresh()

    def _with_sequencer(self, fn) -> None:
        with self._lock:
            seq, account = self.sequencer, self._task_events
        if seq is not None:
            self._in_loop(lambda: self._act(seq, fn, account))

    def _act(self, seq: TaskSequencer, fn, account) -> None:
        """On the control thread: the operator's action, and the task's account of it at once,
        not after the next cycle (a recording stopped right after an Abort still says who
        aborted)."""
        fn(seq)
        record = self.runtime.thread.latest().record
        if record is not None:
            account(record)

    def pause(self) -> None:
        """Hold at once, out of band (as Stop does), and pause the sequence."""
        self.runtime.thread.stop_now()
        self.runtime.note("Pause")
        self._with_sequencer(lambda s: s.pause())

    def abort(self) -> None:
        """Hold at once, out of band, and end the sequence."""
        self.runtime.thread.stop_now()
        self.runtime.note("Abort")
        self._with_sequencer(lambda s: s.abort())

    def stop(self) -> None:
        """The operator's Stop: the task pauses too."""
        self._with_sequencer(lambda s: s.pause("stopped by the operator"))

    def on_cycle(self, record) -> None:
        """On the control thread, after every cycle."""
        seq = self.sequencer
        if seq is not None:
            seq.on_cycle(record, self.runtime.clock.now(), self.runtime.loop.bend)
            self._task_events(record)

    # -------------------------------------------------------------- display

    def refresh(self) -> None:
        seq = self.sequencer
        locked = self.running()
        for button in (self.add_button, self.up_button, self.delete_button, self.load_button):
            if button.disabled != locked:
                button.disabled = locked
        active = seq.index if seq is not None and seq.state is TaskState.RUNNING else None
        rows = []
        for i, s in enumerate(self.steps):
            mark = "▶ " if i == active else ""
            act = "" if s.action == "none" else f", then {s.action}"
            rows.append(f"{mark}{i + 1}. {s.name}{act}")
        self.list_md.content = "  \n".join(rows) if rows else "No waypoints yet."
        if seq is None:
            self.progress_md.content = self.progress_md.content or ""
            return
        done = min(seq.index, len(seq.steps))
        text = f"**task {seq.state.value}**: {done} / {len(seq.steps)} waypoints done"
        if seq.message:
            text += f"  \n{seq.message}"
        self.progress_md.content = text


class _RecordingEvents:
    """task_events' sink in the app: the recording going on, if any (app.ui.run_recording)."""

    def __init__(self, runtime):
        self._runtime = runtime

    def event(self, _time_s: float, text: str, error: bool = False) -> None:
        self._runtime.recorder.event(text)

    def set_scene(self, reference_bend=None, goal_base_m=None) -> None:
        self._runtime.show_in_records(reference_bend, goal_base_m)
