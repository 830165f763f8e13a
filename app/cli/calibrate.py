"""`python -m app calibrate camera|tendons --config F --out FILE`.

camera: app.runs.camera_calibration_run (the robot through a few safe poses, the camera pose
fitted, a poor fit refused); FILE holds [camera] base_position_m and base_wxyz, which
`--calibration FILE` or `[camera] calibration = FILE` applies.

tendons: with the robot held straight, every section at a known length (--length-m, default
each section's shortest), records every tendon servo's present position as its zero and writes
the tendons file (length_at_zero_m, or lengths_at_zero_m one a spool where the tendons differ,
as tendons routed from the base do; zero_ticks) that `[devices.actuator] calibration` names.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from app.config import Config, ConfigError
from app.config.robot_model import model_from_config
from app.control.clock import WallClock
from app.runs.camera_calibration_run import calibrate_camera_command, calibration_poses
from drivers.interfaces import DeviceError

__all__ = ["calibrate_camera_command", "calibrate_tendons_command", "calibration_poses",
           "load_with_calibration", "with_calibration"]


def calibrate_tendons_command(cfg: Config, out: Path, length_m: float | None,
                              progress=print) -> int:
    act = cfg.devices.actuator
    if act.type != "dynamixel":
        raise ConfigError("devices.actuator.type: the tendon calibration is for the Dynamixel "
                          "actuator (the simulated robot needs none)")
    model = model_from_config(cfg)
    # The robot straight: each section at --length-m, or at its own shortest.
    sections_m = model.length_min_m if length_m is None else np.full(model.sections, length_m)
    if np.any(sections_m < model.length_min_m) or np.any(sections_m > model.length_max_m):
        raise ConfigError(f"--length-m: must be within every section's length range "
                          f"[{model.length_min_m.max()}, {model.length_max_m.min()}] m")
    zero_m = model.straight_lengths(sections_m)       # (N, T): routed from the base, the sums
    from app.devices.factory import open_servo_bus
    from drivers.dynamixel.bus import PRESENT_POSITION
    from drivers.dynamixel.turns import save_turns, turns_path

    with open_servo_bus(cfg, model, WallClock().now) as bus:
        ids = [i for row in act.ids for i in row]
        for servo in ids:
            try:
                bus.ping(servo)
            except DeviceError as exc:
                raise DeviceError(f"servo {servo} does not answer on {act.port}: {exc}") from exc
        present = bus.sync_read(PRESENT_POSITION, ids, signed=True)
    ticks = [[present[i] for i in row] for row in act.ids]
    out.parent.mkdir(parents=True, exist_ok=True)
    # The turns the actuator will trust from now on are the ones just calibrated.
    save_turns(turns_path(out), {i: present[i] for row in act.ids for i in row})
    # One number where every tendon is as long (the paper's robot), else one a spool.
    lengths = (f"length_at_zero_m = {zero_m.flat[0]:.6f}\n" if np.ptp(zero_m) < 1e-12 else
               f"lengths_at_zero_m = {np.round(zero_m, 6).tolist()}\n")
    out.write_text(
        f"# Tendon calibration by `python -m app calibrate tendons`, "
        f"{time.strftime('%Y-%m-%d %H:%M')}:\n"
        f"# the robot straight, its sections {', '.join(f'{v:g}' for v in sections_m)} m "
        f"long.\n" + lengths + f"zero_ticks = {ticks}\n")
    progress(f"zero positions: {ticks}; wrote {out} and {turns_path(out).name}")
    return 0


def load_with_calibration(args, path, need_reference: bool = False) -> Config:
    """The configuration at path, with the command line's --calibration (if any) applied."""
    from app.config import load_config

    return with_calibration(load_config(path, need_reference=need_reference),
                            getattr(args, "calibration", None))


def with_calibration(cfg: Config, path: str | None) -> Config:
    """cfg with a camera calibration file applied (None: as it is)."""
    if path is None:
        return cfg
    from app.config import apply_camera_calibration

    return apply_camera_calibration(dataclasses.replace(
        cfg, camera=dataclasses.replace(cfg.camera)), Path(path).resolve())
