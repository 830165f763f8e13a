"""The sweep runner (app.runs.sweep): the same outcomes whatever the backend and --jobs, a run
that raises recorded with its reason while the others go on, files sent back from a worker
that does not share the file system, and a sweep interrupted then resumed that runs only the
missing runs and gives the same table."""

import json
import signal
import subprocess
import sys
import time

import pytest

from app.runs.compare import main as compare_main
from app.runs.sweep import DONE_FILE, RunSpec, SweepOptions, execute, run_sweep
from tests.app.runs.conftest import ROOT

pytestmark = pytest.mark.sim_clock

SMALL = dict(count=2, duration_s=2.0, laws=("paper", "broyden"), profiles=("ideal",),
             sections=(2,), record=False)


def square(params: dict, folder) -> dict:
    """A run for the tests: writes a file, fails when asked to."""
    if params.get("fail"):
        raise RuntimeError(f"run {params['n']} was told to fail")
    (folder / "out.txt").write_text(f"{params['n']}\n")
    return {"n": params["n"], "square": params["n"] ** 2}


def specs(count: int, fail=()) -> list[RunSpec]:
    return [RunSpec({"n": n, **({"fail": True} if n in fail else {})}, f"runs/{n:02d}",
                    f"run {n}") for n in range(count)]


def test_a_run_that_raises_is_recorded_with_its_reason_and_the_others_go_on(tmp_path):
    sweep = run_sweep(specs(5, fail={2}), square, tmp_path, SweepOptions(jobs=2))
    assert [o.ok for o in sweep.outcomes] == [True, True, False, True, True]
    assert sweep.outcomes[2].error == "RuntimeError: run 2 was told to fail"
    assert [r["square"] for r in sweep.results] == [0, 1, 9, 16]
    assert sweep.exit_status == 1 and sweep.ran == 5 and sweep.shared_files is True
    assert not (tmp_path / "runs/02" / DONE_FILE).exists()
    assert (tmp_path / "runs/03/out.txt").read_text() == "3\n"
    progress = json.loads((tmp_path / "progress.json").read_text())
    assert (progress["done"], progress["failed"], progress["finished"]) == (5, 1, True)
    # Resumed: the failed run is run again (told to succeed now), the others are not.
    again = run_sweep(specs(5), square, tmp_path, SweepOptions(jobs=2, resume=True))
    assert again.ran == 1 and again.exit_status == 0
    assert [o.resumed for o in again.outcomes] == [True, True, False, True, True]


def test_a_worker_elsewhere_sends_its_files_back(tmp_path):
    """A worker that cannot read the sweep's token is not on its file system: it runs in a
    folder of its own and its files come back with the outcome."""
    (tmp_path / ".sweep_token").write_text("the driver's")
    raw = execute(square, specs(1)[0], str(tmp_path), "another machine's")
    assert raw["shared"] is False and raw["files"] == {"out.txt": b"0\n"}
    assert not (tmp_path / "runs").exists()


def test_a_specification_changed_is_run_again_on_resume(tmp_path):
    run_sweep(specs(2), square, tmp_path, SweepOptions(jobs=1))
    changed = [RunSpec({"n": 7}, "runs/00", "run 0, now 7"), specs(2)[1]]
    again = run_sweep(changed, square, tmp_path, SweepOptions(jobs=1, resume=True))
    assert [o.resumed for o in again.outcomes] == [False, True]
    assert again.results[0]["square"] == 49


@pytest.fixture
def local_ray():
    """A local Ray of 2 CPUs (about 3 s to start)."""
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             logging_level="WARNING")
    yield ray
    ray.shutdown()


def test_compare_gives_the_same_summary_on_every_backend_and_any_jobs(tmp_path, local_ray):
    """2 laws, 2 references, 2 s runs: summary.json bit for bit the same from one process,
    two, and Ray's tasks."""
    texts = {}
    for name, options in {"jobs_1": SweepOptions(jobs=1), "jobs_2": SweepOptions(jobs=2),
                          "ray": SweepOptions(backend="ray", jobs=2)}.items():
        assert compare_main(tmp_path / name, options=options, **SMALL) == 0
        texts[name] = (tmp_path / name / "summary.json").read_bytes()
        progress = json.loads((tmp_path / name / "progress.json").read_text())
        assert (progress["backend"], progress["done"]) == (options.backend, 4)
    assert texts["jobs_1"] == texts["jobs_2"] == texts["ray"]
    summary = json.loads(texts["ray"])
    assert set(summary["ideal"]["2_sections"]) == {"paper", "broyden"}
    assert all(e["runs"] == 2 for e in summary["ideal"]["2_sections"].values())


def test_an_interrupted_compare_resumed_gives_the_table_of_an_uninterrupted_one(tmp_path):
    """Ctrl-C after two of six runs: exit 130, those two kept (and the table written from
    them); --resume runs the other four only, and the table is the one a sweep that was never
    interrupted writes."""
    args = ["--laws", "paper", "broyden", "--references", "3", "--duration-s", "20",
            "--profiles", "ideal", "--sections", "2", "--no-mcap", "--jobs", "2"]

    def compare(out, *extra):
        return [sys.executable, "-m", "app", "compare", "--out", str(out), *args, *extra]

    out = tmp_path / "interrupted"
    proc = subprocess.Popen(compare(out), cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 240
    while len(list(out.rglob(DONE_FILE))) < 2:
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()[0]
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    said, _ = proc.communicate(timeout=60)
    assert proc.returncode == 130, said
    assert "interrupted (Ctrl-C)" in said
    kept = {p: p.stat().st_mtime_ns for p in out.rglob(DONE_FILE)}
    assert 2 <= len(kept) < 6 and (out / "table.md").exists()
    resumed = subprocess.run(compare(out, "--resume"), cwd=ROOT, capture_output=True,
                             text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    progress = json.loads((out / "progress.json").read_text())
    assert (progress["resumed"], progress["done"]) == (len(kept), 6)
    assert {p: p.stat().st_mtime_ns for p in kept} == kept      # not run again
    whole = subprocess.run(compare(tmp_path / "whole"), cwd=ROOT, capture_output=True,
                           text=True, timeout=300)
    assert whole.returncode == 0, whole.stderr
    assert (out / "table.md").read_text() == (tmp_path / "whole" / "table.md").read_text()
    assert (out / "summary.json").read_bytes() == (tmp_path / "whole/summary.json").read_bytes()


def test_with_address_auto_a_sweep_joins_the_running_cluster_and_leaves_it_running(tmp_path):
    """RAY_ADDRESS=auto: the sweep attaches to the cluster `ray start --head` started, runs its
    runs and leaves the cluster running."""
    import os
    from pathlib import Path

    pytest.importorskip("ray")
    ray_cli = str(Path(sys.executable).parent / "ray")
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    subprocess.run([ray_cli, "start", "--head", "--num-cpus", "2", "--include-dashboard",
                    "false", "--disable-usage-stats"], env=env, check=True,
                   capture_output=True, timeout=120)
    try:
        out = tmp_path / "out"
        done = subprocess.run(
            [sys.executable, "-m", "app", "compare", "--out", str(out), "--laws", "paper",
             "--references", "2", "--duration-s", "2", "--profiles", "ideal", "--sections",
             "2", "--no-mcap", "--backend", "ray"], cwd=ROOT, capture_output=True, text=True,
            timeout=300, env={**env, "RAY_ADDRESS": "auto"})
        assert done.returncode == 0, done.stderr
        progress = json.loads((out / "progress.json").read_text())
        assert (progress["backend"], progress["done"], progress["failed"]) == ("ray", 2, 0)
        status = subprocess.run([ray_cli, "status"], env={**env, "RAY_ADDRESS": "auto"},
                                capture_output=True, text=True, timeout=60)
        assert status.returncode == 0 and "2.0 CPU" in status.stdout, status.stdout
    finally:
        subprocess.run([ray_cli, "stop", "--force"], env=env, capture_output=True, timeout=120)
