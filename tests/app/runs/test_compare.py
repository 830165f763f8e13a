"""The comparison's table and figure from its runs (the runs themselves: `make bench-paper`,
`python -m app compare`; here only what turns them into the table)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from app.runs.compare import references, rows_from_runs, summarize, table_markdown
from tests.app.runs.conftest import read_run_mcap

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock

ROOT = Path(__file__).resolve().parents[3]


def metrics(px, converged=True, fault=None):
    m = {"converged": converged, "steady_state": {"task_px": px, "task_mm": 1.0,
                                                  "config_px": 2 * px, "config_mm": 2.0},
         "settling_time_s": {"stringent": 7.0, "relaxed": 5.0},
         "truth": {"tip_error_mm": 3.0, "shape_error_mm": 4.0}}
    if fault:
        m["fault"] = fault
    return m


def test_runs_become_a_table_and_faulted_runs_are_counted_not_averaged(tmp_path):
    for i, (px, conv, fault) in enumerate([(1.0, True, None), (3.0, True, None),
                                           (90.0, False, "marker 0 lost for more than 1 s")]):
        folder = tmp_path / "runs" / "realistic_2_sections" / "paper" / f"ref_{i:02d}"
        folder.mkdir(parents=True)
        (folder / "metrics.json").write_text(json.dumps(metrics(px, conv, fault)))
    rows = rows_from_runs(tmp_path)
    assert {(r["profile"], r["sections"], r["law"]) for r in rows} == {("realistic", 2, "paper")}
    e = summarize(rows)["realistic"]["2_sections"]["paper"]
    assert e["runs"] == 3 and e["converged"] == 2 and e["faulted"] == 1
    assert e["task_px"] == [2.0, 1.0] and e["faults"] == ["marker 0 lost for more than 1 s"]
    table = table_markdown(summarize(rows))
    assert "| realistic | 2 | paper | 2/3 | 1 | 2.00 ± 1.00 |" in table
    assert "| paper (hardware) | 2 | paper | 6/6 | - | 9.5 ± 4.7 |" in table


def test_the_references_are_the_same_for_every_law_and_the_tendons_hold_them():
    from app.config import load_config
    from app.config.robot_model import model_from_config
    from app.runs.paper_protocol import PROFILES, SCENARIOS

    a, b = references(2, 3), references(2, 3)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    model = model_from_config(load_config(SCENARIOS / PROFILES["realistic"][2]))
    for lengths in a:
        assert model.shape_problems(lengths) == []


def test_bad_arguments_are_refused_with_status_2(tmp_path):
    for args in (["--laws", "pid"], ["--profiles", "moon"], ["--from-runs"]):
        proc = subprocess.run([sys.executable, "-m", "app", "compare", "--out",
                               str(tmp_path / "none"), *args], cwd=ROOT, capture_output=True,
                              text=True, timeout=60)
        assert proc.returncode == 2, (args, proc.stderr)


def test_a_comparison_run_writes_its_run_mcap_beside_its_metrics(tmp_path):
    from app.runs.compare import run_one, sweep_specs

    (spec,) = sweep_specs(1, 2.0, ("paper",), ("ideal",), (2,), True)
    assert spec.folder == "runs/ideal_2_sections/paper/ref_00"
    assert spec.params["lengths"] == references(2, 1)[0].tolist()
    folder = tmp_path / spec.folder
    folder.mkdir(parents=True)
    row = run_one(spec.params, folder)
    run = read_run_mcap(folder / "run.mcap")
    rows = (folder / "log.csv").read_text().splitlines()[1:]
    assert len(run["/servo"]) == len(rows) == row["metrics"]["cycles"]
    assert "/camera/depth" not in run                 # a sweep's records leave the depth out
    assert len(run["/camera/color"]) == len(rows)


def test_a_paper_protocol_run_writes_its_run_mcap_beside_its_log(tmp_path):
    """`paper`'s runs (app.runs.paper_protocol.protocol_run, each of its twelve): run.mcap
    beside log.csv, a /servo message and a frame a cycle, the errors log.csv has."""
    import csv
    import dataclasses

    from app.runs.paper_protocol import protocol_configs, protocol_run

    cfg = protocol_configs(2, 1)[0]
    cfg = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, duration_s=2.0))
    metrics = protocol_run(cfg, tmp_path / "2_sections_0", "2 sections, reference 0", True)
    folder = tmp_path / "2_sections_0"
    run = read_run_mcap(folder / "run.mcap")
    rows = list(csv.DictReader((folder / "log.csv").open()))
    assert len(run["/servo"]) == len(rows) == len(run["/camera/color"]) == metrics["cycles"]
    assert "/camera/depth" not in run
    for (_, _, servo), row in zip(run["/servo"], rows, strict=True):
        assert servo["err_px"][-1] == pytest.approx(float(row["err2_px"]), abs=1e-3)
    assert (folder / "plot.png").stat().st_size > 0 and (folder / "metrics.json").is_file()


def test_the_paper_sweep_runs_the_protocol_configurations():
    """paper through the sweep runner (app.runs.paper_protocol.sweep_specs): each run's
    configuration, rebuilt from its JSON specification in a worker, is the protocol's."""
    import json

    from app.config import load_config, to_dict
    from app.runs.paper_protocol import (
        PROFILES,
        SCENARIOS,
        protocol_config,
        protocol_configs,
        sweep_specs,
    )

    specs = sweep_specs(3, "ideal", False)
    assert [s.folder for s in specs] == [f"{n}_sections_{i}" for n in (2, 3) for i in range(3)]
    for n in (2, 3):
        for i, cfg in enumerate(protocol_configs(n, 3)):
            p = json.loads(json.dumps(specs[3 * (n - 2) + i].params))
            rebuilt = protocol_config(load_config(SCENARIOS / PROFILES["ideal"][n]),
                                      p["lengths"], p["seed"])
            assert to_dict(rebuilt) == to_dict(cfg)


def test_a_run_that_failed_is_in_the_table_with_its_reason():
    rows = [{"profile": "ideal", "sections": 2, "law": "paper", "index": 0, "fault": None,
             "metrics": {"converged": True,
                         "steady_state": dict.fromkeys(("task_px", "task_mm", "config_px",
                                                        "config_mm"), 1.0),
                         "settling_time_s": {"stringent": 5.0, "relaxed": 4.0},
                         "truth": {"tip_error_mm": 0.2, "shape_error_mm": 0.3}}}]
    failed = [{"profile": "ideal", "sections": 2, "law": "paper", "index": 1,
               "error": "RuntimeError: the plant diverged"}]
    summary = summarize(rows, failed)
    entry = summary["ideal"]["2_sections"]["paper"]
    assert (entry["runs"], entry["failed"]) == (1, 1)
    assert entry["failures"] == ["ref 1: RuntimeError: the plant diverged"]
    table = table_markdown(summary)
    assert "| ideal | 2 | paper | 1/1 | 0 (+1 failed) |" in table
    assert "- ideal, 2 sections, paper, ref 1: RuntimeError: the plant diverged" in table


def test_on_the_realistic_profile_every_reference_runs_calibrated_and_not(tmp_path):
    """The lab's protocol (app.runs.paper_protocol.sweep_specs with calibrations): each
    reference once with the camera calibration and once without, and a run's configuration
    servoes through the calibrated camera."""
    from app.config.robot_model import model_from_config
    from app.runs.compare import run_config
    from app.runs.paper_protocol import sweep_specs

    cal = tmp_path / "cal.toml"
    cal.write_text("[camera]\nbase_position_m = [0.01, -0.25, 0.7]\n"
                   "base_wxyz = [0.7071068, -0.7071068, 0.0, 0.0]\n")
    specs = sweep_specs(2, "realistic", False, {2: cal})
    two = [s for s in specs if s.params["sections"] == 2]
    assert [s.folder for s in two] == ["2_sections_0", "2_sections_0_uncalibrated",
                                       "2_sections_1", "2_sections_1_uncalibrated"]
    assert [s.params["calibration"] for s in two] == [str(cal), None] * 2
    assert all(s.params["calibration"] is None for s in specs if s.params["sections"] == 3)
    ref = two[0].params["lengths"]
    calibrated = model_from_config(run_config("realistic", 2, "paper", ref, 0, 1.0, str(cal)))
    configured = model_from_config(run_config("realistic", 2, "paper", ref, 0, 1.0))
    assert calibrated.cam_T_base[0, 3] == pytest.approx(0.01)
    assert configured.cam_T_base[0, 3] != pytest.approx(0.01)
