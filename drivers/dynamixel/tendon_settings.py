"""What the Dynamixel tendon actuator is given (drivers.dynamixel.actuator): the servos, their
spools, the stops, the speed limit and the watchdog."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drivers.dynamixel.spool import SpoolCalibration

RPM_PER_PROFILE_UNIT = 0.229


@dataclass(frozen=True)
class DynamixelTendonSettings:
    ids: np.ndarray                 # (N, T) servo ids, in the order of the model's tendons
    calibration: SpoolCalibration
    # The tendons' stops: one number, or (N, T) one a motor (routed from the base, the sums of
    # the sections' ranges along its path).
    length_min_m: float | np.ndarray
    length_max_m: float | np.ndarray
    max_speed_mps: float            # the tendon speed limit: the servos' profile velocity
    watchdog_s: float = 0.5
    error_poll_s: float = 0.25
    profile_velocity: int | None = None   # None: from max_speed_mps
    turns_path: Path | None = None  # the saved multi-turn positions (None: not kept)
    # Cycles in a row whose positions could not be read (no reply, or one that does not parse)
    # before it is a fault; each such cycle keeps the last measured lengths and is counted.
    missed_replies_limit: int = 3
    # The control period (s): a command's transfers and their retries end within
    # RETRY_SHARE of it, or the cycle holds and counts a missed reply (None: no deadline).
    period_s: float | None = None


# The share of a control period that a command's bus transfers may take, retries included: the
# rest is the cycle's own (a frame, detection, the law); three periods trip the watchdog.
RETRY_SHARE = 0.5


def profile_velocity_for(speed_mps: float, spool_radius_m: float) -> int:
    """X-series profile velocity (0.229 rpm units, at least 1) for a tendon speed."""
    rpm = speed_mps / (2 * np.pi * spool_radius_m) * 60.0
    return max(1, int(np.floor(rpm / RPM_PER_PROFILE_UNIT)))
