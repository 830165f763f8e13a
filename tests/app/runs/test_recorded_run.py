"""A run.mcap read back for review (app.runs.recorded_run): what the loop recorded, cycle by
cycle, from an indexed file by seeking and from a file cut short by streaming."""

import cv2
import numpy as np
import pytest

from app.config import ConfigError, load_config
from app.config.robot_model import model_from_config
from app.runs.recorded_run import RecordedRun
from core.metrics import error_norms
from tests.app.runs.conftest import record_faulting_run

pytestmark = pytest.mark.sim_clock


@pytest.fixture(scope="module")
def faulting_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("run") / "run.mcap"
    return path, record_faulting_run(path)


def test_every_cycle_reads_back_as_the_loop_recorded_it(faulting_run):
    path, records = faulting_run
    with RecordedRun(path) as run:
        assert run.indexed and len(run.servo) == len(records)
        assert run.times_s == pytest.approx([r.time_s - records[0].time_s for r in records])
        assert [m["mode"] for m in run.servo] == [r.mode.value for r in records]
        # The error plotted is log.csv's: the whole shape's and the end effector's.
        errors = run.errors_px()
        k = 20
        norms = error_norms(records[k].features[None], records[k].reference)
        assert errors[k] == pytest.approx([norms["config_px"][0], norms["task_px"][0]])
        assert np.isnan(errors[-1]).all()         # covered: no marker, no error
        cycle = run.cycle(k)
        image = cv2.imdecode(np.frombuffer(cycle.jpeg, np.uint8), cv2.IMREAD_COLOR)
        assert image.shape == (run.intrinsics.height, run.intrinsics.width, 3)
        # The image is that cycle's (JPEG: within a few grey levels), not a neighbour's.
        assert np.abs(image.astype(float) - records[k].color_bgr).mean() < 3
        # The overlay: both markers outlined (closed), the estimated arc (open), the two
        # reference circles where the reference features are; the shapes in the base frame.
        closed = [line for line in cycle.overlay.lines if line[1]]
        assert len(closed) == 2 and len(cycle.overlay.lines) == 3
        centres = np.array([c[0] for c in cycle.overlay.circles])
        assert centres == pytest.approx(records[k].reference[:, :2])
        assert set(cycle.shapes) == {"estimate", "reference", "truth"}
        assert cycle.shapes["truth"][0].shape[1] == 3
        model = model_from_config(load_config(None))
        np.testing.assert_allclose(run.cam_T_base, model.cam_T_base, atol=1e-9)
        assert run.intrinsics == model.intrinsics
        # The fault, in the events as an error, at the cycle that faulted.
        faults = [e for e in run.events if e.error]
        first_fault = next(i for i, r in enumerate(records) if r.mode.value == "fault")
        assert faults and "lost for more than 1 s" in faults[0].text
        assert faults[0].time_s == pytest.approx(run.times_s[first_fault])
        assert run.index_at(faults[0].time_s) == first_fault
        assert run.cycle(len(records) - 1).overlay.circles      # the reference stays


def test_a_file_cut_short_is_read_to_its_last_complete_chunk(faulting_run, tmp_path):
    path, records = faulting_run
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])       # as SIGKILL leaves one: no summary
    with RecordedRun(cut) as run:
        assert not run.indexed and 0 < len(run.servo) < len(records)
        k = len(run.servo) - 1
        assert run.servo[k]["time_s"] == pytest.approx(records[k].time_s)
        assert run.cycle(k).jpeg is not None


def test_what_is_not_a_run_is_refused_by_name(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        RecordedRun(tmp_path / "missing.mcap")
    text = tmp_path / "notes.mcap"
    text.write_text("not an mcap file\n")
    with pytest.raises(ConfigError, match="notes.mcap"):
        RecordedRun(text)
