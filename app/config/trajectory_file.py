"""A trajectory file: timed goal points as CSV, one a row, in the camera frame like
`goal_point_m`:

    t_s,x_m,y_m,z_m
    0.0,0.00,0.05,0.62
    0.5,0.01,0.05,0.62

Read with the csv module (four named columns need no pandas); every value must be a finite
number, and the times must not decrease (checked with the rest of [reference])."""

from __future__ import annotations

import csv
import math
from pathlib import Path

from app.config.errors import ConfigError
from app.config.reference import TrajectoryPoint

COLUMNS = ("t_s", "x_m", "y_m", "z_m")


def read_trajectory_csv(path: str | Path) -> list[TrajectoryPoint]:
    """The points of a trajectory CSV; a ConfigError naming the file, and the row, when it is
    missing, unreadable or has a bad value."""
    where = f"reference.trajectory: {path}"
    try:
        with open(path, newline="") as f:
            reader = csv.DictReader(f, skipinitialspace=True)
            rows = list(reader)
            header = tuple(reader.fieldnames or ())
    except FileNotFoundError as exc:
        raise ConfigError(f"{where}: no such file") from exc
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ConfigError(f"{where}: cannot be read ({exc})") from exc
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise ConfigError(f"{where}: needs the columns {', '.join(COLUMNS)} (missing "
                          f"{', '.join(missing)})")
    points = []
    for line, row in enumerate(rows, start=2):
        values = []
        for column in COLUMNS:
            text = (row.get(column) or "").strip()
            try:
                value = float(text)
            except ValueError:
                value = math.nan
            if not math.isfinite(value):
                raise ConfigError(f"{where}: line {line}: {column} must be a finite number, "
                                  f"got {text!r}")
            values.append(value)
        points.append(TrajectoryPoint(t_s=values[0], goal_point_m=values[1:]))
    if not points:
        raise ConfigError(f"{where}: has no points")
    return points
