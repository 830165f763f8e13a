"""The app's task panel while a task runs: its waypoints cannot be edited, and Pause and Abort
hold the robot at once, out of band, as Stop does."""

import json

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
    """... and a recording has the task's account: the waypoint begun, its shape in
    /robot/shape, who aborted."""
    from core.pcc import backbone_points
    from tests.app.runs.conftest import read_run_mcap

    app = app_with_two_waypoints(tmp_path)
    panel = app.task_panel
    try:
        app.recording.folder.value = "task_run"
        app.toggle_recording()
        panel.run()
        assert wait_for(panel.running, 10)
        assert wait_for(lambda: app.thread.latest().cycles > 3, 10)
        panel.abort()
        assert app.devices.actuator.command(np.full((2, 3), 0.15)).held
        assert wait_for(lambda: panel.sequencer.state is TaskState.FAILED, 10)
        assert panel.sequencer.message == "aborted by the operator"
        app.toggle_recording()        # at once: the account of the Abort is in it all the same
    finally:
        app.close()
    run = read_run_mcap(tmp_path / "task_run" / "run.mcap")
    said = [m.message for _, _, m in run["/events"]]
    assert "task: waypoint 1 of 2, 'waypoint 1'" in said
    assert "task: aborted by the operator" in said, said
    first = panel.steps[0].payload["lengths"]
    wanted = app.runtime.model.bend_from_lengths(first)
    shapes = [e for _, _, scene in run["/robot/shape"] for e in scene.entities
              if e.id == "reference"]
    assert shapes, "no reference shape in /robot/shape"
    tip = shapes[-1].lines[0].points[-1]
    np.testing.assert_allclose([tip.x, tip.y, tip.z], backbone_points(wanted, 16)[-1],
                               atol=1e-9)


def test_pause_and_abort_at_random_phases_on_the_twin_leave_no_goal_written_after_the_hold(
        tmp_path):
    """The panel's Pause and Abort, 30 of each at random phases of the control cycle, while a
    task servoes the digital twin (the twin's 200 Stops at random phases are
    tests/app/devices/test_twin.py's): the emulator's own record of goal writes shows none after
    either returned (the loop's own hold after them writes nothing either)."""
    import time

    from tests.app.devices.twin_setup import twin_config

    cfg = twin_config(tmp_path, rate_hz=30)
    cfg.app.files_folder = str(tmp_path)
    app = OperatorApp(cfg, port=0)
    panel, period = app.task_panel, 1.0 / cfg.controller.rate_hz
    emulator = app.devices.twin.bench.emulator
    tendons = [int(i) for i in np.ravel(cfg.devices.actuator.ids)]

    def goals() -> int:
        written = emulator.all_goals()
        return sum(len(written[i]) for i in tendons)

    rng = np.random.default_rng(11)
    late, presses = 0, {"pause": 0, "abort": 0}
    try:
        for uv in [(700.0, 430.0), (600.0, 400.0)]:
            assert app.preview_pixel(uv).solution.reachable
            assert panel.add_waypoint()
        for k in range(60):
            before = goals()
            panel.run()
            assert wait_for(lambda before=before: goals() > before + 6, 5), \
                (k, app.thread.latest().record.message)
            time.sleep(float(rng.uniform(0.0, period)))      # a random phase of the cycle
            press = "pause" if k % 2 == 0 else "abort"
            getattr(panel, press)()
            presses[press] += 1
            held = goals()
            time.sleep(2 * period)                           # the loop runs on, held
            late += goals() - held
            assert wait_for(lambda: not panel.running(), 5)
    finally:
        app.close()
    print(f"twin: {presses} at random phases, {late} goal writes after them")
    assert late == 0 and presses == {"pause": 30, "abort": 30}
    assert json.loads((tmp_path / "twin_tendons.twin.json").read_text())[
        "violations_last_run"] == {}
