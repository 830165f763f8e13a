"""`python -m app export lerobot RUN_DIR... --out DATASET_DIR`: recorded runs as one LeRobot v3
dataset, an episode a run (app.runs.lerobot_export)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from app.config import ConfigError


def add_export_parser(sub) -> None:
    export = sub.add_parser("export", help="write recorded runs in another format")
    formats = export.add_subparsers(dest="format", required=True)
    lerobot = formats.add_parser(
        "lerobot", help="recorded runs (their run.mcap) as one LeRobot v3 dataset, an episode "
                        "a run; load it with lerobot's LeRobotDataset(..., root=DATASET_DIR, "
                        "video_backend='pyav')")
    lerobot.add_argument("runs", nargs="+", type=Path, metavar="RUN_DIR",
                         help="a run's folder (experiment, task trial, app recording) or its "
                              "run.mcap")
    lerobot.add_argument("--out", type=Path, required=True, metavar="DATASET_DIR",
                         help="the dataset's folder (new, or empty)")
    lerobot.add_argument("--task", default=argparse.SUPPRESS,
                         help="every episode's task text (default: each run's own)")
    lerobot.add_argument("--json", action="store_true",
                         help="print what was written as JSON (episodes, frames, fps, tasks)")
    lerobot.set_defaults(func=export_lerobot_command)


def export_lerobot_command(args) -> int:
    from app.runs.lerobot_dataset import dataset_available
    from app.runs.recorded_run import reading_available

    missing = reading_available() or dataset_available()
    if missing:
        raise ConfigError(f"export lerobot: {missing}")
    from app.runs.lerobot_export import export_lerobot

    out = args.out
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ConfigError(f"--out: {out}: not an empty folder (a dataset is written into a "
                          "new one)")
    task = getattr(args, "task", None)
    if task is not None and not task.strip():
        raise ConfigError("--task: empty")
    written = export_lerobot(args.runs, out, task,
                             progress=(lambda _m: None) if args.json else print)
    if args.json:
        print(json.dumps(written))
    return 0
