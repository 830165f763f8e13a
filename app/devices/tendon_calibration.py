"""The tendons calibration file (what `calibrate tendons` writes): the length of every tendon at
the servos' recorded zero positions, read into the spools' length <-> tick map."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.config import Config, ConfigError, build, read_toml
from drivers.dynamixel.spool import SpoolCalibration


@dataclass
class TendonCalibrationFile:
    """What `calibrate tendons` writes: tendon length at the recorded zero positions."""

    length_at_zero_m: float
    zero_ticks: list[list[int]]



def load_tendon_calibration(cfg: Config) -> SpoolCalibration:
    act = cfg.devices.actuator
    key = "devices.actuator.calibration"
    try:
        data = read_toml(act.calibration)
    except ConfigError as exc:
        raise ConfigError(f"{key}: {exc} (write it with `python -m app calibrate tendons`)") \
            from exc
    cal = build(TendonCalibrationFile, data, act.calibration)
    n = cfg.robot.sections
    ticks = np.array(cal.zero_ticks)
    if ticks.shape != (n, 3):
        raise ConfigError(f"{act.calibration}: zero_ticks needs {n} lists of 3 positions")
    r = cfg.robot
    if not r.length_min_m <= cal.length_at_zero_m <= r.length_max_m:
        raise ConfigError(f"{act.calibration}: length_at_zero_m must be within the length stops "
                          f"[{r.length_min_m}, {r.length_max_m}] m")
    directions = np.ones((n, 3)) if act.directions is None else np.array(act.directions, float)
    return SpoolCalibration(cal.length_at_zero_m, ticks.astype(np.int64), act.spool_radius_m,
                            directions)
