"""The app's task panel while a task runs: its waypoints cannot be edited, and Pause and Abort
hold the robot at once, out of band, as Stop does."""

import numpy as np

from app.config import load_config
from app.tasks.sequencer import TaskState
from app.ui.operator_app import OperatorApp
from tests.app.waiting import wait_for


def app_with_two_waypoints(tmp_path):
    cfg = load_config(None)
    cfg.app.files_folder = str(tmp_path)
    app = OperatorApp(cfg, port=0)
    for uv in [(700.0, 430.0), (600.0, 400.0)]:
        assert app.preview_pixel(uv).solution.reachable
        assert app.task_panel.add_waypoint()
    return app


def test_a_running_task_cannot_be_edited_and_pause_holds_at_once(tmp_path):
    app = app_with_two_waypoints(tmp_path)
    panel = app.task_panel
    try:
        panel.run()
        assert wait_for(panel.running, 10)
        panel.refresh()
        assert panel.add_button.disabled and panel.delete_button.disabled
        assert panel.up_button.disabled and panel.load_button.disabled
        assert not panel.add_waypoint()
        panel.delete(0)
        panel.move_up(1)
        panel.load(str(tmp_path / "any.toml"))
        assert [s.name for s in panel.steps] == ["waypoint 1", "waypoint 2"]
        assert "running" in panel.progress_md.content
        sequence = panel.sequencer
        panel.pause()
        # Held out of band: the actuator refuses a command before the next cycle has run.
        assert app.devices.actuator.command(np.full((2, 3), 0.15)).held
        assert wait_for(lambda: sequence.state is TaskState.PAUSED, 10)
        assert panel.sequencer is sequence and sequence.message == "paused by the operator"
        panel.refresh()
        assert not panel.add_button.disabled
    finally:
        app.close()


def test_abort_holds_at_once_and_ends_the_task(tmp_path):
    app = app_with_two_waypoints(tmp_path)
    panel = app.task_panel
    try:
        panel.run()
        assert wait_for(panel.running, 10)
        panel.abort()
        assert app.devices.actuator.command(np.full((2, 3), 0.15)).held
        assert wait_for(lambda: panel.sequencer.state is TaskState.FAILED, 10)
        assert panel.sequencer.message == "aborted by the operator"
    finally:
        app.close()
