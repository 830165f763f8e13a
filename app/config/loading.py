"""Loading a configuration: strict TOML into the schema, file paths made relative to the file
they were written in, a camera calibration file applied, validation; and the plain dict of a
configuration for the JSON records."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import numpy as np

from app.config.errors import ConfigError
from app.config.errors import require as _require
from app.config.schema import Config, validate
from app.config.strict import build, coerce, read_toml
from app.config.trajectory_file import read_trajectory_csv


def resolve_paths(cfg: Config, folder: Path) -> Config:
    """Make the file paths in a configuration absolute: relative ones are relative to the
    folder of the file they were written in. Applies a camera calibration file."""
    def absolute(p: str) -> str:
        return str((folder / p).resolve())

    if cfg.reference is not None and cfg.reference.obstacles is not None:
        cfg.reference.obstacles = absolute(cfg.reference.obstacles)
    if cfg.reference is not None and isinstance(cfg.reference.trajectory, str):
        cfg.reference.trajectory = read_trajectory_csv(absolute(cfg.reference.trajectory))
    if cfg.devices.camera.path:
        cfg.devices.camera.path = absolute(cfg.devices.camera.path)
    cfg.devices.actuator.calibration = absolute(cfg.devices.actuator.calibration)
    if cfg.devices.twin.state:
        cfg.devices.twin.state = absolute(cfg.devices.twin.state)
    if cfg.camera.calibration is not None:
        cfg.camera.calibration = absolute(cfg.camera.calibration)
        try:
            apply_camera_calibration(cfg, cfg.camera.calibration)
        except ConfigError as exc:
            raise ConfigError(f"camera.calibration: {exc}") from exc
    return cfg


def apply_camera_calibration(cfg: Config, path: str | Path) -> Config:
    """Take [camera] base_position_m and base_wxyz from a calibration file (what `calibrate
    camera` writes); any other key there is an error."""
    data = read_toml(path)
    cam = data.get("camera")
    if not isinstance(cam, dict) or set(data) - {"camera", "calibration"}:
        raise ConfigError(f"{path}: a camera calibration holds a [camera] table "
                          "(base_position_m, base_wxyz) and optionally [calibration]")
    for key in cam:
        if key not in ("base_position_m", "base_wxyz"):
            raise ConfigError(f"{path}: camera.{key}: unknown key (known here: "
                              "base_position_m, base_wxyz)")
    pose = []
    for key, size in (("base_position_m", 3), ("base_wxyz", 4)):
        if key not in cam:
            raise ConfigError(f"{path}: camera.{key}: required")
        value = coerce(cam[key], list[float], f"{path}: camera.{key}")
        _require(len(value) == size, f"{path}: camera.{key}", f"must have {size} numbers")
        pose.append(value)
    _require(pose[0][2] > 0, f"{path}: camera.base_position_m",
             "the robot base must be in front of the camera (z > 0)")
    _require(np.linalg.norm(pose[1]) > 1e-6, f"{path}: camera.base_wxyz",
             "must be a non-zero quaternion")
    cfg.camera.calibrated_pose = (pose[0], pose[1])
    cfg.camera.calibration = str(path)
    return cfg


def load_config(path: str | Path | None, *, need_reference: bool = False) -> Config:
    """Load and validate a TOML file (None: all defaults)."""
    if path is None:
        return validate(Config(), need_reference=need_reference)
    path = Path(path)
    cfg = resolve_paths(build(Config, read_toml(path)), path.parent)
    return validate(cfg, need_reference=need_reference)


def loads_config(text: str, *, need_reference: bool = False) -> Config:
    """Load and validate TOML text."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML ({exc})") from exc
    return config_from_dict(data, need_reference=need_reference)


def config_from_dict(data: dict, *, need_reference: bool = False) -> Config:
    """Build and validate a configuration from a dict in the TOML's shape (what to_dict gives,
    e.g. a sweep's run specification; its paths taken as they are)."""
    return validate(build(Config, data), need_reference=need_reference)


def to_dict(cfg: Config) -> dict:
    """Plain dict of the configuration (None values dropped), for JSON records."""
    def strip(v):
        if isinstance(v, dict):
            return {k: strip(x) for k, x in v.items() if x is not None}
        if isinstance(v, list):
            return [strip(x) for x in v]
        return v
    return strip(dataclasses.asdict(cfg))
