"""The command line's sweeps: `task --trials`, `compare` and `paper`, each through the sweep
runner (app.runs.sweep) with the options of app.cli.sweep_options."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from app.cli.calibrate import load_with_calibration
from app.config import ConfigError


def task(args) -> int:
    """`task FILE --trials N --out DIR`: the trials, through the sweep runner in simulation."""
    from app.cli.sweep_options import sweep_options
    from app.runs.sweep import SweepOptions
    from app.tasks.runner import run_task
    from app.tasks.task_file import load_task

    task = load_task(args.task)
    if args.config is not None:
        # The task's world and waypoints on another configuration's robot and devices (the
        # digital twin's, to rehearse it; the lab's, to run it), as `serve --task` does.
        task = dataclasses.replace(task, config=load_with_calibration(args, args.config))
    if args.trials < 1:
        raise ConfigError("--trials: must be at least 1")
    if not 0 <= args.first_seed < 2**31 - args.trials:
        raise ConfigError("--first-seed: must be in [0, 2^31) with its trials")

    def progress(r):
        status = "success" if r.success else f"failed: {r.reason}"
        clock = "simulated" if task.config.devices.simulated else "on the wall clock"
        print(f"  seed {r.seed}: {status} ({r.duration_s:.0f} s {clock})", flush=True)

    from app.runs.run_mcap import mcap_available

    no_mcap = mcap_available()
    if no_mcap:
        print(f"note: {no_mcap}", file=sys.stderr)
    options = sweep_options(args)
    if not task.config.devices.simulated and options != SweepOptions(verbose=options.verbose):
        raise ConfigError("--backend, --jobs, --address, --resume: trials on devices run one "
                          "after the other, in this process (the robot is its own)")
    summary = run_task(task, args.trials, Path(args.out), args.first_seed, progress,
                       record=no_mcap is None, options=options)
    print(f"{summary['task']}: {summary['successes']}/{summary['trials']} succeeded"
          + (f", {len(summary['failed'])} failed to run" if summary["failed"] else "")
          + (" (interrupted)" if summary["interrupted"] else "")
          + f"; wrote {Path(args.out) / 'results.json'}")
    unrecorded = [t for t in summary.get("trials_detail", []) if t.get("run_mcap_error")]
    for trial in unrecorded:
        print(f"  seed {trial['seed']}: {trial['run_mcap_error']}", file=sys.stderr)
    if summary["interrupted"]:
        return 130
    return 0 if summary["successes"] == summary["trials"] and not unrecorded else 1


def compare(args) -> int:
    """`compare --out DIR`: every law on the same references (app.runs.compare)."""
    from app.cli.sweep_options import sweep_options
    from app.runs.compare import LAWS, PROFILES
    from app.runs.compare import main as compare_main

    for law in args.laws:
        if law not in LAWS:
            raise ConfigError(f"--laws: unknown law {law!r} (one of {', '.join(LAWS)})")
    for profile in args.profiles:
        if profile not in PROFILES:
            raise ConfigError(f"--profiles: unknown profile {profile!r} "
                              f"(one of {', '.join(PROFILES)})")
    if args.references < 1 or not 1.0 <= args.duration_s <= 600:
        raise ConfigError("--references must be >= 1 and --duration-s in [1, 600]")
    try:
        return compare_main(Path(args.out), args.references, args.duration_s,
                            sweep_options(args), tuple(args.laws), tuple(args.profiles),
                            tuple(args.sections), from_runs=args.from_runs,
                            record=not args.no_mcap)
    except FileNotFoundError as exc:
        raise ConfigError(f"--from-runs: {exc}") from exc


def paper(args) -> int:
    """`paper --out DIR`: the paper's protocol beside its tables (app.runs.paper_protocol)."""
    from app.cli.sweep_options import sweep_options
    from app.runs.paper_protocol import main as paper_main

    return paper_main(out_dir=Path(args.out), trials=args.trials, profile=args.profile,
                      record=not args.no_mcap, options=sweep_options(args))
