"""Where a sweep's runs go (app.runs.sweep): local processes (multiprocessing's pool) or a Ray
cluster (Ray's tasks, a CPU need declared for each). Both take [(index, (run_one, spec, out_dir,
token))] and yield (index, app.runs.sweep.execute's outcome) as the runs finish; close() stops
what is still running (Ctrl-C).

Ray is imported only here and only for --backend ray (the `cluster` extra). With --address, or
RAY_ADDRESS in the environment ("auto": the cluster that `ray start --head` started on this
machine), the sweep attaches to that cluster and never starts or stops one; without, it starts a
local Ray of --jobs CPUs for the sweep and stops it at the end.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool

from app.config import ConfigError


def open_backend(options, run_one=None):
    """run_one: the sweep's run, whose module the local workers import before they start."""
    if options.backend == "ray":
        return RayBackend(options.workers if options.jobs else None, options.address,
                          options.cpus_per_run)
    return ProcessesBackend(options.workers, () if run_one is None else (run_one.__module__,))


def _ignore_sigint() -> None:
    # Ctrl-C is the driver's to handle: it stops the workers itself. A worker that took the
    # SIGINT would end its run as "interrupted" (the robot holds), a result that is not one.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class ProcessesBackend:
    def __init__(self, jobs: int, preload=()):
        # forkserver: workers forked from a clean server process, not from the driver (which
        # may hold threads), with the run's modules imported once, there (preload: taken by
        # the first sweep of a process, which starts the server). concurrent.futures, not
        # multiprocessing.Pool: a worker that dies (a crash in a native library) breaks its
        # futures with an error instead of hanging.
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(["app.runs.sweep", *preload])
        self._pool = ProcessPoolExecutor(jobs, mp_context=context, initializer=_ignore_sigint)
        self._futures: dict = {}

    def run(self, tasks):
        from app.runs.sweep import execute

        self._futures = {self._pool.submit(execute, *args): index for index, args in tasks}
        for future in as_completed(self._futures):
            index = self._futures.pop(future)
            try:
                yield index, future.result()
            except BrokenProcessPool as exc:
                yield index, _died(f"the worker process died ({exc})")

    def close(self) -> None:
        running = bool(self._futures)
        # Ctrl-C: the runs still going are stopped. concurrent.futures (3.11) has no public
        # call for it (3.14's terminate_workers); its processes are taken before shutdown()
        # lets go of them.
        processes = list((getattr(self._pool, "_processes", None) or {}).values())
        if running:
            for process in processes:
                process.terminate()
        self._pool.shutdown(wait=True, cancel_futures=True)
        for process in processes:
            process.join(5.0)
        self._futures = {}


class RayBackend:
    def __init__(self, jobs: int | None, address: str | None, cpus_per_run: float):
        try:
            import ray
        except ImportError as exc:
            raise ConfigError("--backend ray needs Ray: pip install -e '.[cluster]'") from exc
        self._ray = ray
        address = address or os.environ.get("RAY_ADDRESS") or None
        self._connected = False
        if not ray.is_initialized():
            if address:
                ray.init(address=address, log_to_driver=False, logging_level="WARNING")
            else:
                # "local": a Ray of its own, even beside a cluster `ray start` left running
                # (which ray.init() would otherwise join, refusing num_cpus).
                ray.init(address="local", num_cpus=jobs or os.cpu_count() or 1,
                         include_dashboard=False, log_to_driver=False, logging_level="WARNING")
            self._connected = True       # ours to disconnect (and, if local, to stop)
        from app.runs.sweep import execute

        self._remote = ray.remote(num_cpus=cpus_per_run, max_retries=0)(execute)
        self._pending: dict = {}

    def run(self, tasks):
        ray = self._ray
        self._pending = {self._remote.remote(*args): index for index, args in tasks}
        while self._pending:
            done, _ = ray.wait(list(self._pending), num_returns=1)
            for ref in done:
                index = self._pending.pop(ref)
                try:
                    outcome = ray.get(ref)
                except Exception as exc:  # noqa: BLE001 - the worker died (its node, memory)
                    outcome = _died(f"the Ray worker died ({type(exc).__name__}: {exc})")
                yield index, outcome

    def close(self) -> None:
        for ref in self._pending:
            self._ray.cancel(ref, force=True)
        self._pending = {}
        if self._connected:
            self._ray.shutdown()


def _died(reason: str) -> dict:
    """The outcome of a run whose worker died under it (no result, no files)."""
    return {"ok": False, "result": None, "error": reason, "wall_s": 0.0, "shared": None}
