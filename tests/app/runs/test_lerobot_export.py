"""`export lerobot`: recorded runs as one LeRobot v3 dataset, read back with pyarrow and PyAV
(tests/app/runs/lerobot_reading.py) against the recordings themselves."""

import json
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.cli.main import main
from app.runs.lerobot_dataset import merge_stats, vector_stats
from tests.app.runs.conftest import two_sections_scenario
from tests.app.runs.lerobot_reading import assert_episode_is_the_run, read_dataset

ROOT = Path(__file__).resolve().parents[3]
STATE = ["section1.tendon1.length_m", "section1.tendon2.length_m", "section1.tendon3.length_m",
         "section2.tendon1.length_m", "section2.tendon2.length_m", "section2.tendon3.length_m",
         "section1.length_m", "section1.curvature_per_m", "section1.direction_rad",
         "section2.length_m", "section2.curvature_per_m", "section2.direction_rad",
         "gripper.closed"]


def export(capsys, *args) -> tuple[int, dict | str]:
    capsys.readouterr()
    code = main(["export", "lerobot", *map(str, args), "--json"])
    out, err = capsys.readouterr()
    return code, json.loads(out) if code == 0 else err


def assert_layout(ds, episodes: int, tasks: list[str]) -> None:
    """info.json, the tasks and the stats as the format has them."""
    info = ds.info
    frames = sum(e["length"] for e in ds.episodes)
    assert info["codebase_version"] == "v3.0" and info["total_episodes"] == episodes
    assert info["total_frames"] == frames == len(ds.data["index"]) == len(ds.video)
    assert info["splits"] == {"train": f"0:{episodes}"} and isinstance(info["fps"], int)
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    features = info["features"]
    assert features["observation.state"]["names"] == STATE
    assert features["action"]["names"] == STATE[:6] + ["gripper.closed"]
    assert features["observation.images.color"]["dtype"] == "video"
    assert features["observation.images.color"]["shape"] == [720, 1280, 3]
    np.testing.assert_array_equal(ds.data["index"], np.arange(frames))
    assert sorted(ds.tasks.values()) == sorted(tasks) and info["total_tasks"] == len(tasks)
    for e in ds.episodes:
        assert e["tasks"] == [ds.tasks[int(ds.data["task_index"][e["dataset_from_index"]])]]
    # The dataset's stats are the data's own.
    state = ds.data["observation.state"]
    stats = ds.stats["observation.state"]
    np.testing.assert_allclose(stats["mean"], state.mean(0), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(stats["std"], state.std(0), rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(stats["min"], state.min(0))
    assert stats["count"] == [frames]
    image = np.array(ds.stats["observation.images.color"]["mean"])
    assert image.shape == (3, 1, 1) and np.all((0 < image) & (image < 1))


@pytest.mark.sim_clock
def test_an_experiment_and_a_task_trial_are_one_dataset_of_their_cycles(tmp_path, capsys):
    scenario = two_sections_scenario(tmp_path, 2.0)
    assert main(["experiment", str(scenario), "--out", str(tmp_path / "experiment")]) == 0
    assert main(["task", str(ROOT / "static/tasks/pouring.toml"), "--trials", "1",
                 "--out", str(tmp_path / "task")]) == 0
    trial = tmp_path / "task" / "trial_0"
    code, written = export(capsys, tmp_path / "experiment", trial, "--out", tmp_path / "ds")
    assert code == 0, written
    assert written["episodes"] == 2 and written["fps"] == 10
    ds = read_dataset(tmp_path / "ds")
    assert_layout(ds, 2, ["reach the reference shape", "pouring"])
    assert_episode_is_the_run(ds, 0, tmp_path / "experiment/run.mcap", gripper=False)
    assert_episode_is_the_run(ds, 1, trial / "run.mcap", gripper=True)
    # The pour closes the gripper on the cup and opens it again: both in the episode.
    closed = ds.data["observation.state"][ds.data["episode_index"] == 1][:, -1]
    assert closed.max() == 1.0 and closed[-1] == 0.0
    # The experiment has no gripper: an open one.
    assert np.all(ds.data["observation.state"][ds.data["episode_index"] == 0][:, -1] == 0)


@pytest.mark.sim_clock
def test_what_cannot_be_a_dataset_is_refused_by_name(tmp_path, capsys):
    code, err = export(capsys, tmp_path, "--out", tmp_path / "ds")
    assert code == 2 and "no run.mcap" in err
    fast = tmp_path / "fast.toml"
    fast.write_text(two_sections_scenario(tmp_path, 1.0).read_text()
                    + "\n[controller]\nrate_hz = 20\n")
    assert main(["experiment", str(tmp_path / "s.toml"), "--out", str(tmp_path / "a")]) == 0
    assert main(["experiment", str(fast), "--out", str(tmp_path / "b")]) == 0
    code, err = export(capsys, tmp_path / "a", tmp_path / "b", "--out", tmp_path / "ds")
    assert code == 2 and "20 Hz" in err and "10 Hz" in err and "one rate" in err
    three = tmp_path / "three.toml"
    three.write_text((ROOT / "static/scenarios/three_sections.toml").read_text()
                     + "\n[run]\nduration_s = 1.0\n")
    assert main(["experiment", str(three), "--out", str(tmp_path / "c")]) == 0
    code, err = export(capsys, tmp_path / "a", tmp_path / "c", "--out", tmp_path / "ds")
    assert code == 2 and "3 sections of 3 tendons" in err and "one robot" in err
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("")
    code, err = export(capsys, tmp_path / "a", "--out", tmp_path / "full")
    assert code == 2 and "not an empty folder" in err
    code, err = export(capsys, tmp_path / "a", "--out", tmp_path / "ds2", "--task", " ")
    assert code == 2 and "--task" in err
    assert not (tmp_path / "ds").exists() and not (tmp_path / "ds2").exists()


def test_the_apps_record_writes_a_dataset_and_export_joins_it_to_an_experiment(tmp_path,
                                                                                capsys):
    from app.config import load_config
    from app.ui.operator_app import OperatorApp

    cfg = load_config(None)
    cfg.app.files_folder = str(tmp_path)
    app = OperatorApp(cfg, port=0)
    try:
        app.recording.lerobot.value = True           # the panel's checkbox, as a click sets it
        app.recording._on_lerobot(None)
        app.recording.folder.value = "rec"
        assert app.preview_pixel((700.0, 430.0)).solution.reachable
        app.toggle_recording()
        app.start()
        time.sleep(2.0)
        app.toggle_recording()
        note = app.recording.markdown.content
    finally:
        app.close()
    rec = tmp_path / "rec"
    assert "LeRobot dataset" in note and "frames" in note, note
    own = read_dataset(rec / "lerobot")
    assert own.info["total_episodes"] == 1
    assert own.tasks == {0: "reach the operator's goals"}
    assert_episode_is_the_run(own, 0, rec / "run.mcap", gripper=True)
    assert main(["experiment", str(two_sections_scenario(tmp_path, 1.0)),
                 "--out", str(tmp_path / "experiment")]) == 0
    code, written = export(capsys, rec, tmp_path / "experiment", "--out", tmp_path / "ds",
                           "--task", "servo")
    assert code == 0, written
    ds = read_dataset(tmp_path / "ds")
    assert_layout(ds, 2, ["servo"])
    assert_episode_is_the_run(ds, 0, rec / "run.mcap", gripper=True)
    assert_episode_is_the_run(ds, 1, tmp_path / "experiment/run.mcap", gripper=False)


@pytest.mark.sim_clock
@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(1, 30), min_size=1, max_size=5), st.integers(1, 3),
       st.integers(0, 2**31 - 1))
def test_merged_stats_are_the_stats_of_the_whole(lengths, width, seed):
    """The dataset's stats from its episodes' (pooled mean and variance) equal the stats of all
    the frames at once; min and max exactly."""
    rng = np.random.default_rng(seed)
    parts = [rng.normal(size=(k, width)) * rng.uniform(0.1, 5) + rng.normal() for k in lengths]
    merged = merge_stats([vector_stats(p) for p in parts])
    whole = np.concatenate(parts)
    np.testing.assert_allclose(merged["mean"], whole.mean(0), atol=1e-10)
    np.testing.assert_allclose(merged["std"], whole.std(0), atol=1e-9)
    np.testing.assert_array_equal(merged["min"], whole.min(0))
    np.testing.assert_array_equal(merged["max"], whole.max(0))
    assert merged["count"].tolist() == [len(whole)]
