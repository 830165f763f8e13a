"""One sweep runner for compare, paper and task trials: a list of run specifications in, one
outcome per run out, in the order given, the same whatever the backend (app.runs.sweep_backends:
local processes, or Ray).

A run is `run_one(params, folder) -> dict`: a module-level function (the backends send it by
name), params JSON (everything the run depends on: its seed, reference, law...), folder where
it writes its files. Its result must be JSON too: it is kept beside the run's files, in
`sweep_run.json`, with the hash of its specification, and that file, written last and by the
driver, is what marks a run complete. `--resume` takes the runs whose sweep_run.json has the
same hash and runs the others (failed runs, unfinished runs, runs of another specification).

Workers write into the run's folder when they share the driver's file system (the driver leaves
a token in the sweep's folder: a worker that reads it there is on the same file system); a
worker that does not runs in a folder of its own and sends the files back with its result, and
the driver writes them. Ctrl-C stops the workers; the finished runs are kept, and the caller
writes its table from them.
"""

from __future__ import annotations

import hashlib
import json
import os
import secrets
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from app.config import ConfigError

BACKENDS = ("processes", "ray")
DONE_FILE = "sweep_run.json"
TOKEN_FILE = ".sweep_token"


@dataclass(frozen=True)
class RunSpec:
    """params: JSON, all the run depends on; folder: its outputs' folder, relative to the
    sweep's; label: how the progress and the table name it."""
    params: dict
    folder: str
    label: str

    @property
    def key(self) -> str:
        """The specification's hash (sha256 of its canonical JSON)."""
        text = json.dumps(self.params, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True)
class SweepOptions:
    backend: str = "processes"
    jobs: int | None = None           # runs at once; None: the machine's cores
    address: str | None = None        # ray: a cluster's address, "auto"; None: RAY_ADDRESS
    resume: bool = False
    verbose: bool = False             # a line per run besides the progress bar
    cpus_per_run: float = 1.0         # what a run asks of a Ray node

    def __post_init__(self):
        if self.backend not in BACKENDS:
            raise ConfigError(f"--backend: {self.backend!r} is not one of {', '.join(BACKENDS)}")
        if self.jobs is not None and self.jobs < 1:
            raise ConfigError("--jobs: must be at least 1")
        if self.address is not None and self.backend != "ray":
            raise ConfigError("--address: only with --backend ray")

    @property
    def workers(self) -> int:
        return self.jobs or os.cpu_count() or 1


@dataclass
class RunOutcome:
    spec: RunSpec
    ok: bool
    result: dict | None
    error: str | None          # why it failed (it raised): "Type: message"
    wall_s: float
    resumed: bool = False      # taken from an earlier sweep (--resume)


@dataclass
class SweepResult:
    """outcomes: one per spec, in the specs' order; None where a run did not finish (the sweep
    was interrupted)."""
    outcomes: list
    interrupted: bool = False
    wall_s: float = 0.0
    ran: int = 0               # runs this sweep ran (not resumed)
    shared_files: bool | None = None
    failed: list = field(default_factory=list)

    @property
    def finished(self) -> list[RunOutcome]:
        return [o for o in self.outcomes if o is not None]

    @property
    def results(self) -> list[dict]:
        return [o.result for o in self.outcomes if o is not None and o.ok]

    @property
    def exit_status(self) -> int:
        """130 interrupted, 1 a run failed, else 0."""
        return 130 if self.interrupted else 1 if self.failed else 0


def execute(run_one, spec: RunSpec, out_dir: str, token: str) -> dict:
    """In a worker: run one spec; never raises for the run's own errors."""
    out = Path(out_dir)
    try:
        shared = (out / TOKEN_FILE).read_text() == token
    except OSError:
        shared = False
    scratch = None if shared else Path(tempfile.mkdtemp(prefix="shapeservo-run-"))
    folder = out / spec.folder if shared else scratch / "run"
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    try:
        # Through JSON here, so that a fresh result and one resumed from its file are equal.
        outcome = {"ok": True, "error": None,
                   "result": json.loads(json.dumps(run_one(spec.params, folder)))}
    except Exception as exc:  # noqa: BLE001 - a run's failure is its outcome, not the sweep's
        outcome = {"ok": False, "result": None, "error": f"{type(exc).__name__}: {exc}"}
    outcome["wall_s"] = time.perf_counter() - t0
    outcome["shared"] = shared
    if scratch is not None:
        outcome["files"] = {str(p.relative_to(folder)): p.read_bytes()
                            for p in sorted(folder.rglob("*")) if p.is_file()}
        shutil.rmtree(scratch, ignore_errors=True)
    return outcome


def run_sweep(specs: list[RunSpec], run_one, out_dir: Path, options: SweepOptions,
              title: str = "sweep", progress_stream=None) -> SweepResult:
    """Run every spec (those already complete skipped with options.resume) on the backend;
    the outcomes in the specs' order. Ctrl-C ends it with interrupted=True."""
    from app.runs.sweep_backends import open_backend
    from app.runs.sweep_progress import SweepProgress

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    keys = [s.key for s in specs]
    if len(set(s.folder for s in specs)) != len(specs):
        raise ValueError("two runs of the sweep share a folder")
    outcomes: list = [None] * len(specs)
    if options.resume:
        for i, spec in enumerate(specs):
            outcomes[i] = _resumed(out_dir, spec, keys[i])
    todo = [i for i, o in enumerate(outcomes) if o is None]
    token = secrets.token_hex(16)
    (out_dir / TOKEN_FILE).write_text(token)
    progress = SweepProgress(title, len(specs), len(specs) - len(todo), out_dir, options,
                             progress_stream)
    result = SweepResult(outcomes)
    t0 = time.perf_counter()
    backend = open_backend(options, run_one) if todo else None
    try:
        if backend is not None:
            for i, raw in backend.run([(i, (run_one, specs[i], str(out_dir), token))
                                       for i in todo]):
                outcomes[i] = _finish(out_dir, specs[i], keys[i], raw)
                result.ran += 1
                if raw["shared"] is not None:
                    result.shared_files = raw["shared"]
                progress.update(outcomes[i])
    except KeyboardInterrupt:
        result.interrupted = True
    finally:
        if backend is not None:
            backend.close()
        result.wall_s = time.perf_counter() - t0
        result.failed = [o for o in result.finished if not o.ok]
        progress.close(result.interrupted)
    return result


def _resumed(out_dir: Path, spec: RunSpec, key: str) -> RunOutcome | None:
    try:
        done = json.loads((out_dir / spec.folder / DONE_FILE).read_text())
    except (OSError, ValueError):
        return None
    if done.get("key") != key:
        return None
    return RunOutcome(spec, True, done["result"], None, float(done.get("wall_s", 0.0)),
                      resumed=True)


def _finish(out_dir: Path, spec: RunSpec, key: str, raw: dict) -> RunOutcome:
    folder = out_dir / spec.folder
    for name, data in raw.get("files", {}).items():    # from a worker elsewhere
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
    outcome = RunOutcome(spec, raw["ok"], raw["result"], raw["error"], raw["wall_s"])
    done = folder / DONE_FILE
    if outcome.ok:
        folder.mkdir(parents=True, exist_ok=True)
        part = done.with_suffix(".part")
        part.write_text(json.dumps({"key": key, "label": spec.label, "params": spec.params,
                                    "wall_s": outcome.wall_s, "result": outcome.result},
                                   indent=1) + "\n")
        part.replace(done)            # whole or absent: a Ctrl-C cannot leave half of it
    else:
        done.unlink(missing_ok=True)  # an earlier success of this folder is not this run's
    return outcome
