"""The tendons calibration file (what `calibrate tendons` writes): the length of every tendon at
the servos' recorded zero positions, read into the spools' length <-> tick map."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.config import Config, ConfigError, build, read_toml
from drivers.dynamixel.spool import SpoolCalibration


@dataclass
class TendonCalibrationFile:
    """What `calibrate tendons` writes: the tendon lengths at the recorded zero positions, one
    number (the robot straight with every section that long) or one a spool (N, T)."""

    zero_ticks: list[list[int]]
    length_at_zero_m: float | None = None
    lengths_at_zero_m: list[list[float]] | None = None


def load_tendon_calibration(cfg: Config) -> SpoolCalibration:
    from app.config.robot_model import model_from_config

    act = cfg.devices.actuator
    key = "devices.actuator.calibration"
    try:
        data = read_toml(act.calibration)
    except ConfigError as exc:
        raise ConfigError(f"{key}: {exc} (write it with `python -m app calibrate tendons`)") \
            from exc
    cal = build(TendonCalibrationFile, data, act.calibration)
    model = model_from_config(cfg)
    shape = model.lengths_shape
    ticks = np.array(cal.zero_ticks)
    if ticks.shape != shape:
        raise ConfigError(f"{act.calibration}: zero_ticks needs {shape[0]} lists of {shape[1]} "
                          "positions")
    if (cal.length_at_zero_m is None) == (cal.lengths_at_zero_m is None):
        raise ConfigError(f"{act.calibration}: give length_at_zero_m (every section straight at "
                          "it) or lengths_at_zero_m (one a spool), not both or neither")
    if cal.length_at_zero_m is not None:
        length = cal.length_at_zero_m
        if np.any(length < model.length_min_m) or np.any(length > model.length_max_m):
            raise ConfigError(f"{act.calibration}: length_at_zero_m must be within every "
                              f"section's length range [{model.length_min_m.max()}, "
                              f"{model.length_max_m.min()}] m")
        zero_m = model.straight_lengths(length)
    else:
        zero_m = np.array(cal.lengths_at_zero_m, float)
        low, high = model.stops_m()
        if zero_m.shape != shape or np.any(zero_m < low) or np.any(zero_m > high):
            raise ConfigError(f"{act.calibration}: lengths_at_zero_m needs {shape[0]} lists of "
                              f"{shape[1]} lengths, each within its tendon's stops")
    directions = np.ones(shape) if act.directions is None else np.array(act.directions, float)
    return SpoolCalibration(zero_m, ticks.astype(np.int64), act.spool_radius_m, directions)
