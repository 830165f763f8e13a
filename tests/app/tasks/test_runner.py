"""Tasks: the file format, and trials in simulation judged by the world."""

import json
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from app.config import ConfigError
from app.tasks.runner import check_waypoints, run_task, run_trial
from app.tasks.task_file import load_task, loads_task
from tests.app.runs.conftest import read_run_mcap

# Trials on the simulated clock: nothing here depends on how long anything takes.
pytestmark = pytest.mark.sim_clock
ROOT = Path(__file__).resolve().parents[3]
TASKS = ROOT / "static" / "tasks"
MINIMAL = """
name = "t"
[world]
[[world.cup]]
name = "a"
position_m = [0.0, 0.0, 0.4]
radius_top_m = 0.04
radius_bottom_m = 0.03
height_m = 0.07
[[world.cup]]
name = "b"
position_m = [0.1, 0.0, 0.4]
radius_top_m = 0.03
radius_bottom_m = 0.02
height_m = 0.05
[success]
kind = "stacked"
stack = ["a", "b"]
[[waypoint]]
name = "w"
goal_point_base_m = [0.0, 0.0, 0.3]
"""


@pytest.mark.parametrize("name", ["cup_stacking", "pouring", "drawer_pulling"])
def test_shipped_tasks_load(name):
    task = load_task(TASKS / f"{name}.toml")
    assert task.spec.waypoint and task.spec.success.kind


@pytest.mark.parametrize("change, key", [
    (("kind = \"stacked\"", "kind = \"stacking\""), "success.kind"),
    (("stack = [\"a\", \"b\"]", "stack = [\"a\", \"c\"]"), "success.stack"),
    (("goal_point_base_m = [0.0, 0.0, 0.3]", "goal_pixel = [600.0, 400.0]"),
     r"waypoint\[0\].goal_pixel"),
    (("name = \"w\"", "name = \"w\"\naction = \"squeeze\""), r"waypoint\[0\].action"),
    (("name = \"w\"", "name = \"w\"\ntimeot_s = 3.0"), r"waypoint\[0\].timeot_s"),
    (("radius_top_m = 0.04", "radius_top_m = 0.02"), r"world.cup\[0\].radius_bottom_m"),
    (("[world]", "[world]\ntable = 0.4"), "world.table"),
])
def test_invalid_task_files_name_the_key(change, key):
    with pytest.raises(ConfigError, match=key):
        loads_task(MINIMAL.replace(*change))


def test_a_four_tendon_robots_waypoints_have_four_lengths_a_section():
    four = MINIMAL.replace(
        "goal_point_base_m = [0.0, 0.0, 0.3]",
        "tendon_lengths_m = [[0.12, 0.13, 0.12, 0.11], [0.12, 0.12, 0.12, 0.12]]"
    ) + "[robot]\ntendons = 4\n"
    task = loads_task(four)
    references = check_waypoints(task)
    assert references[0].shape == (2, 3)          # the features of its two sections
    with pytest.raises(ConfigError, match=r"waypoint\[0\].tendon_lengths_m: needs 2 lists of "
                                          "4 lengths"):
        loads_task(four.replace("0.12, 0.13, 0.12, 0.11", "0.12, 0.13, 0.12"))


@pytest.mark.parametrize("name", ["cup_stacking", "pouring", "drawer_pulling"])
def test_one_trial_of_each_shipped_task_succeeds(name):
    result = run_trial(load_task(TASKS / f"{name}.toml"), seed=3)
    assert result.success, result.reason
    assert len(result.waypoint_errors_px) == len(load_task(TASKS / f"{name}.toml").spec.waypoint)


def test_a_task_without_markers_tracks_the_robot_past_the_cup_it_holds():
    """Markerless tracking, no marker drawn: the cup in the gripper (30 mm past the tip, in
    the body's gate) stretched the last section 11-33 mm until it was lost at the grasp; left
    out past the end cap, the pour succeeds (the cup held upright and tilted 80 deg). Cup
    stacking and drawer pulling without markers: tests/benchmarks/bench_markerless_tasks.py."""
    import dataclasses

    task = load_task(TASKS / "pouring.toml")
    cfg = task.config
    cfg.camera = dataclasses.replace(cfg.camera, tracking="markerless")
    cfg.sim = dataclasses.replace(cfg.sim, draw_markers=False)
    result = run_trial(task, seed=3)
    assert result.success, result.reason


def test_an_unreachable_waypoint_fails_the_trial_with_its_reason():
    task = loads_task(MINIMAL.replace("goal_point_base_m = [0.0, 0.0, 0.3]",
                                      "goal_point_base_m = [0.0, 0.0, 0.9]"))
    result = run_trial(task, seed=0)
    assert not result.success and "reach" in result.reason


def test_results_json_and_cli(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "app", "task", str(TASKS / "drawer_pulling.toml"),
                           "--trials", "2", "--out", str(tmp_path)], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    res = json.loads((tmp_path / "results.json").read_text())
    assert {"task", "trials", "successes", "success_rate", "mean_trial_s",
            "trials_detail"} <= set(res)
    assert res["task"] == "drawer pulling" and res["trials"] == 2
    assert res["successes"] == sum(t["success"] for t in res["trials_detail"])
    assert res["success_rate"] == res["successes"] / 2
    for t in res["trials_detail"]:
        assert {"seed", "success", "reason", "duration_s", "waypoint_errors_px"} <= set(t)
        # One run.mcap a trial (app.runs.run_mcap): a /servo message and a frame every cycle,
        # for as long as the trial lasted (simulated time, 10 Hz).
        run = read_run_mcap(tmp_path / f"trial_{t['seed']}" / "run.mcap")
        cycles = len(run["/servo"])
        assert cycles == len(run["/camera/color"])
        assert abs(cycles - t["duration_s"] * 10) <= 3, (cycles, t["duration_s"])
        assert run["/servo"][-1][2]["time_s"] == pytest.approx(t["duration_s"], abs=0.25)
        # The sequence's own account among the events: every waypoint, the gripper's actions.
        said = [m.message for _, _, m in run["/events"] if m.message.startswith("task: ")]
        task = load_task(TASKS / "drawer_pulling.toml")
        for i, wp in enumerate(task.spec.waypoint):
            assert f"task: waypoint {i + 1} of {len(task.spec.waypoint)}, {wp.name!r}" in said
        assert any(m.startswith("task: grasp the handle: ") for m in said), said   # gripper
        # Each waypoint's goal in /robot/shape from the cycle it begins, in the base frame.
        goals = []
        for _, _, scene in run["/robot/shape"]:
            for e in scene.entities:
                if e.id == "goal":
                    p = e.spheres[0].pose.position
                    goal = [round(p.x, 9), round(p.y, 9), round(p.z, 9)]
                    if not goals or goals[-1] != goal:
                        goals.append(goal)
        wanted = [wp.goal_point_base_m for wp in task.spec.waypoint]
        assert np.allclose(goals, wanted, atol=1e-9) if t["success"] else \
            np.allclose(goals, wanted[:len(goals)], atol=1e-9)
    bad = tmp_path / "bad.toml"
    bad.write_text(MINIMAL.replace("kind = \"stacked\"", "kind = \"juggled\""))
    proc = subprocess.run([sys.executable, "-m", "app", "task", str(bad), "--out",
                           str(tmp_path / "x")], cwd=ROOT, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2 and "success.kind" in proc.stderr


def test_run_task_counts(tmp_path):
    task = loads_task(MINIMAL)
    summary = run_task(task, 1, tmp_path)
    assert summary["trials"] == 1 and summary["successes"] == 0   # nothing was stacked
    assert "b is not inside a" in summary["trials_detail"][0]["reason"]


def test_panel_save_and_load_round_trip(tmp_path):
    from app.config import load_config
    from app.ui.operator_app import OperatorApp

    cfg = load_config(None)
    cfg.app.files_folder = str(tmp_path)
    app = OperatorApp(cfg, port=0)
    try:
        for uv in [(700.0, 430.0), (600.0, 400.0)]:
            assert app.preview_pixel(uv).solution.reachable
            app.task_panel.action.value = "wait"
            assert app.task_panel.add_waypoint()
        app.task_panel.move_up(1)
        path = tmp_path / "built.toml"
        app.task_panel.save(str(path))
        first = [s.reference.copy() for s in app.task_panel.steps]
        app.task_panel.load(str(path))
        loaded = app.task_panel.steps
        assert [s.name for s in loaded] == ["waypoint 2", "waypoint 1"]
        assert all(s.action == "wait" for s in loaded)
        task = load_task(path)
        from app.tasks.runner import waypoint_reference
        for wp, ref in zip(task.spec.waypoint, first, strict=True):
            np.testing.assert_allclose(waypoint_reference(wp, app.model, None), ref, atol=1e-6)
        app.task_panel.delete(0)
        assert [s.name for s in app.task_panel.steps] == ["waypoint 1"]
        # The browser writes only inside [app] files_folder.
        outside = tmp_path.parent / "elsewhere.toml"
        for where in (str(outside), "../elsewhere.toml", "/etc/shapeservo.toml"):
            app.task_panel.save(where)
            assert "Not saved" in app.task_panel.progress_md.content
        assert not outside.exists()
    finally:
        app.close()


def test_an_unreachable_fourth_waypoint_is_refused_before_anything_moves(tmp_path):
    from app.cli.main import main

    text = (ROOT / "static/tasks/cup_stacking.toml").read_text()
    text += ('\n[[waypoint]]\nname = "beyond reach"\ngoal_point_base_m = [0.0, 0.0, 0.9]\n')
    path = tmp_path / "too_far.toml"
    path.write_text(text)
    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert main(["task", str(path), "--out", str(tmp_path / "out")]) == 2
    assert "beyond reach" in err.getvalue()
    assert not (tmp_path / "out").exists()            # no trial ran


def test_goals_are_solved_before_the_task_and_never_on_the_control_thread(monkeypatch):
    import app.tasks.runner as runner

    task = loads_task(MINIMAL.replace('name = "w"', 'name = "w"\ntimeout_s = 15.0'))
    references = check_waypoints(task)
    assert len(references) == len(task.spec.waypoint)
    assert all(r.shape == (task.config.robot.sections, 3) for r in references)
    solved_on = []
    real = runner.waypoint_reference

    def spy(*args, **kwargs):
        solved_on.append(threading.current_thread().name)
        return real(*args, **kwargs)

    monkeypatch.setattr(runner, "waypoint_reference", spy)
    result = run_trial(task, seed=3, references=references)
    assert result.waypoint_errors_px, result.reason     # it servoed to the waypoint
    assert solved_on == []


def test_a_task_goes_to_a_sweep_worker_as_json_and_comes_back_the_same():
    """task --trials through the sweep runner: the task (its spec and configuration, a
    --config's included) as JSON in each trial's specification, rebuilt the same."""
    import dataclasses

    from app.config import load_config, to_dict
    from app.tasks.task_file import task_from_json, task_to_json

    for name in ("drawer_pulling", "cup_stacking", "pouring"):
        task = load_task(TASKS / f"{name}.toml")
        back = task_from_json(json.loads(json.dumps(task_to_json(task))))
        assert back.spec == task.spec and to_dict(back.config) == to_dict(task.config)
    twin = dataclasses.replace(task, config=load_config(
        ROOT / "static/robots/twin_two_sections.toml"))
    back = task_from_json(json.loads(json.dumps(task_to_json(twin))))
    assert to_dict(back.config) == to_dict(twin.config)


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="no /dev/full here")
def test_a_trial_whose_run_mcap_cannot_be_written_says_so():
    """The disk fills up under a trial's run.mcap: the trial runs and is judged as always, and
    its result says why the recording is lost (`task` then exits 1)."""
    result = run_trial(loads_task(MINIMAL), seed=0, mcap_path=Path("/dev/full"))
    assert result.duration_s > 5 and result.waypoint_errors_px      # it ran every waypoint
    assert result.run_mcap_error and "writing failed" in result.run_mcap_error
    assert result.to_json()["run_mcap_error"] == result.run_mcap_error
