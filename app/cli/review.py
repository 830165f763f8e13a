"""`python -m app review DIR/run.mcap`: the operator app read-only on a recording (app.ui.
review_app). It opens no configuration and no device, so the options that would
(--config, --task, --record, --calibration, --foxglove-port) are refused.

Exit status 0 after Ctrl-C, 2 for a file that is not a readable shapeservo run.mcap."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from app.config import ConfigError

DEVICE_OPTIONS = ("config", "task", "record", "calibration", "foxglove_port")


def run(args) -> int:
    given = [f"--{name.replace('_', '-')}" for name in DEVICE_OPTIONS
             if getattr(args, name, None) is not None]
    if given:
        raise ConfigError(f"review: {', '.join(given)} do not apply: a review drives no device "
                          "and records nothing")
    from app.runs.recorded_run import RecordedRun, reading_available

    missing = reading_available()
    if missing:
        raise ConfigError(f"review: {missing}")
    path = Path(args.recording)
    if path.is_dir():
        path = path / "run.mcap"
    from app.ui.review_app import ReviewApp
    from app.ui.web_access import LOOPBACK_HOSTS

    started = time.monotonic()
    with RecordedRun(path) as recording:
        print(f"read {path}: {len(recording.servo)} cycles over {recording.duration_s:.1f} s, "
              f"{len(recording.events)} events in {time.monotonic() - started:.1f} s"
              + ("" if recording.indexed else " (no index: the run was killed; read to its "
                 "last complete chunk)"), flush=True)
        if args.host not in LOOPBACK_HOSTS:
            print(f"note: serving on {args.host}: anyone with the URL below (it holds the "
                  "token) can see the recording", file=sys.stderr)
        app = ReviewApp(recording, host=args.host, port=args.port)
        try:
            print(f"shapeservo review: open {app.url} in a browser (read-only); Ctrl-C quits",
                  flush=True)
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass
        finally:
            app.close()
    return 0
