"""`[reference] trajectory`: timed goal points in the scenario or in a CSV file beside it, read
when the scenario loads; bad points are refused naming the key or the file's line."""

import pytest

from app.config import ConfigError, load_config, loads_config
from app.config.reference_shape import goal_trajectory

pytestmark = pytest.mark.sim_clock

POINTS = """
[reference]
trajectory = [{t_s = 0.0, goal_point_m = [0.03, 0.0, 0.7]},
              {t_s = 2.0, goal_point_m = [0.0, 0.03, 0.7]}]
"""


def test_a_list_of_timed_goals_is_a_goal_reference_interpolated_in_time():
    cfg = loads_config(POINTS, need_reference=True)
    assert cfg.reference.is_goal
    assert goal_trajectory(cfg.reference).at(1.0).tolist() == pytest.approx([0.015, 0.015, 0.7])


def test_a_csv_file_beside_the_scenario_is_read_into_the_points(tmp_path):
    (tmp_path / "path.csv").write_text("t_s, x_m, y_m, z_m\n0,0.03,0,0.7\n1.5,0,0.03,0.7\n")
    (tmp_path / "s.toml").write_text('[reference]\ntrajectory = "path.csv"\n')
    cfg = load_config(tmp_path / "s.toml", need_reference=True)
    assert [p.t_s for p in cfg.reference.trajectory] == [0.0, 1.5]
    assert cfg.reference.trajectory[1].goal_point_m == [0.0, 0.03, 0.7]


@pytest.mark.parametrize(("csv", "message"), [
    (None, r"path\.csv: no such file"),
    ("t_s,x_m,y_m\n0,0,0\n", r"needs the columns t_s, x_m, y_m, z_m \(missing z_m\)"),
    ("t_s,x_m,y_m,z_m\n0,0,0,0.7\n1,nan,0,0.7\n", r"line 3: x_m must be a finite number"),
    ("t_s,x_m,y_m,z_m\n0,0,0,0.7\n1,,0,0.7\n", r"line 3: x_m must be a finite number, got ''"),
    ("t_s,x_m,y_m,z_m\n", r"has no points"),
    ("t_s,x_m,y_m,z_m\n2,0,0,0.7\n1,0,0,0.7\n",
     r"reference\.trajectory\[1\]\.t_s: must be >= 0 and not before the point ahead of it"),
])
def test_a_bad_trajectory_file_names_the_file_and_the_line(tmp_path, csv, message):
    if csv is not None:
        (tmp_path / "path.csv").write_text(csv)
    (tmp_path / "s.toml").write_text('[reference]\ntrajectory = "path.csv"\n')
    with pytest.raises(ConfigError, match=message):
        load_config(tmp_path / "s.toml", need_reference=True)


@pytest.mark.parametrize(("text", "message"), [
    ("trajectory = []", r"reference\.trajectory: needs at least one"),
    ("trajectory = [{t_s = 0.0}]", r"reference\.trajectory\[0\]\.goal_point_m: required"),
    ("trajectory = [{t_s = 0.0, goal_point_m = [0, 0.7]}]",
     r"trajectory\[0\]\.goal_point_m: must have 3 numbers"),
    ("trajectory = [{t_s = -1.0, goal_point_m = [0, 0, 0.7]}]", r"\[0\]\.t_s: must be >= 0"),
    ("trajectory = [{t_s = 0.0, goal_point_m = [0, 0, 0.7], speed = 1}]",
     r"trajectory\[0\]\.speed: unknown key"),
    ("trajectory = 3", r"reference\.trajectory: expected a list"),
    ('trajectory = [{t_s = 0.0, goal_point_m = [0, 0, 0.7]}]\ngoal_point_m = [0, 0, 0.7]',
     r"give exactly one of arcs, tendon_lengths_m, goal_point_m, goal_pixel, trajectory"),
    ('trajectory = [{t_s = 0.0, goal_point_m = [0, 0, 0.7]}]\ngoal_depth_m = 0.7',
     r"reference\.trajectory: takes 3-D goal points"),
])
def test_bad_trajectory_points_name_the_key(text, message):
    with pytest.raises(ConfigError, match=message):
        loads_config("[reference]\n" + text, need_reference=True)


def test_a_trajectory_given_as_a_path_outside_a_file_says_it_is_read_with_the_scenario():
    with pytest.raises(ConfigError, match="a file is read when the scenario loads"):
        loads_config('[reference]\ntrajectory = "path.csv"\n', need_reference=True)
