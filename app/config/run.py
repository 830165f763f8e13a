"""[run]: how long a headless run lasts and where it starts."""

from __future__ import annotations

from dataclasses import dataclass

from app.config.errors import require as _require
from app.config.reference import check_lengths

# "reference": at the reference shape (a trajectory's first point): what a tracking run
# measures is the following, not the approach.
START_MODES = ("retracted", "given", "reference")
MAX_DURATION_S = 3600.0


@dataclass
class RunConfig:
    duration_s: float = 30.0
    start: str = "retracted"
    start_tendon_lengths_m: list[list[float]] | None = None



def validate_run(run: RunConfig, robot) -> None:
    """robot: the RobotConfig whose stops a given start must keep to."""
    _require(0 < run.duration_s <= MAX_DURATION_S, "run.duration_s",
             f"must be in (0, {MAX_DURATION_S:g}] s")
    _require(run.start in START_MODES, "run.start", f"must be one of {', '.join(START_MODES)}")
    if run.start == "given":
        _require(run.start_tendon_lengths_m is not None, "run.start_tendon_lengths_m",
                 'required when run.start = "given"')
        check_lengths(run.start_tendon_lengths_m, robot, "run.start_tendon_lengths_m")
