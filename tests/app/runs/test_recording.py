"""Recording a run in the app: the experiment runner's files plus a video of the overlaid image."""

import json
import time

import cv2
import numpy as np

from app.config import load_config
from app.control.loop import Mode
from app.ui.operator_app import OperatorApp
from core.camera_model import transform_points
from tests.app.runs.conftest import METRIC_KEYS, read_run_mcap


def test_record_a_run(tmp_path):
    cfg = load_config(None)
    cfg.app.files_folder = str(tmp_path)
    app = OperatorApp(cfg, port=0)
    try:
        app.recording.folder.value = "run1"
        solution = app.preview_pixel((700.0, 430.0)).solution
        assert solution.reachable
        goal_base = transform_points(app.runtime.model.base_T_cam, solution.goal_camera_m)
        app.toggle_recording()
        app.start()
        end = time.monotonic() + 40
        while time.monotonic() < end:
            rec = app.thread.latest().record
            settled = "settled" in app.status.markdown.content
            if rec is not None and rec.mode is Mode.RUNNING and settled:
                break
            time.sleep(0.1)
        time.sleep(2.5)                      # two seconds of steady state for the metrics
        metrics = app.toggle_recording()
    finally:
        app.close()
    folder = tmp_path / "run1"
    for name in ("config.json", "log.csv", "metrics.json", "plot.png", "video.mp4"):
        assert (folder / name).stat().st_size > 0, name
    saved = json.loads((folder / "metrics.json").read_text())
    assert saved == json.loads(json.dumps(metrics))
    assert METRIC_KEYS <= set(saved) and saved["converged"]
    assert saved["truth"]["tip_error_mm"] < 3.0 and saved["steady_state"]["task_px"] < 3.0
    rows = (folder / "log.csv").read_text().splitlines()
    assert rows[0].startswith("time_s,mode") and len(rows) > 50
    # run.mcap beside them, on the wall clock: every cycle that log.csv has (none dropped by a
    # busy writer here), in Unix time.
    run = read_run_mcap(folder / "run.mcap")
    assert len(run["/servo"]) == len(rows) - 1 == len(run["/robot/shape"])
    assert len(run["/camera/color"]) > 50
    assert abs(run["/servo"][-1][0] / 1e9 - time.time()) < 60
    last = {e.id: e for e in run["/robot/shape"][-1][2].entities}
    assert set(last) == {"estimate", "reference", "truth", "goal"}
    p = last["goal"].spheres[0].pose.position
    np.testing.assert_allclose([p.x, p.y, p.z], goal_base, atol=1e-9)  # the goal clicked
    said = [m.message for _, _, m in run["/events"]]
    assert said.index("the app: Start") < said.index("running"), said   # who pressed what
    video = cv2.VideoCapture(str(folder / "video.mp4"))
    frames = int(video.get(cv2.CAP_PROP_FRAME_COUNT))
    ok, first = video.read()
    assert ok and frames > 50 and first.shape[:2] == (360, 640)
