"""The command line of a sweep (compare, paper, task --trials): where its runs go, and resuming
one (app.runs.sweep)."""

from __future__ import annotations

import importlib.util

from app.config import ConfigError
from app.runs.sweep import BACKENDS, SweepOptions


def add_sweep_arguments(parser) -> None:
    parser.add_argument("--backend", choices=BACKENDS, default="processes",
                        help="processes: local processes (default); ray: a Ray cluster "
                             "(--address, or RAY_ADDRESS; else a local Ray for the sweep)")
    parser.add_argument("--jobs", type=int, default=None,
                        help="runs at once (default: this machine's cores; with ray and "
                             "no cluster, the local Ray's CPUs)")
    parser.add_argument("--address", default=None,
                        help="ray: the cluster to attach to (auto: the one `ray start "
                             "--head` started here)")
    parser.add_argument("--resume", action="store_true",
                        help="skip the runs whose folder holds complete results of the same "
                             "specification (an interrupted sweep goes on where it stopped)")
    parser.add_argument("--verbose", action="store_true",
                        help="a line per run besides the progress bar")


def sweep_options(args) -> SweepOptions:
    """The sweep's options from parsed arguments; ConfigError when they do not hold."""
    options = SweepOptions(backend=args.backend, jobs=args.jobs, address=args.address,
                           resume=args.resume, verbose=args.verbose)
    if options.backend == "ray" and importlib.util.find_spec("ray") is None:
        raise ConfigError("--backend ray needs Ray: pip install -e '.[cluster]'")
    return options
