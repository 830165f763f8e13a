"""The configuration's schema: one dataclass per TOML table (app.config.robot, camera, sim,
controller, reference, run, devices, app_settings, record, identified), composed here, and
`validate`, which checks each table with its own function and then what spans tables.

One schema serves scenario files (experiments) and robot files (the app). Every key has a
default except [reference] in a scenario.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from app.config.app_settings import AppConfig, validate_app
from app.config.camera import CameraConfig, validate_camera
from app.config.controller import ControllerConfig, validate_controller
from app.config.devices import DevicesConfig, validate_devices
from app.config.errors import require as _require
from app.config.identified import IdentifiedConfig, validate_identified
from app.config.record import RecordConfig, validate_record
from app.config.reference import ReferenceConfig, reference_lengths_m, validate_goal
from app.config.robot import RobotConfig, validate_robot
from app.config.run import RunConfig, validate_run
from app.config.sim import SimConfig, validate_sim


@dataclass
class Config:
    robot: RobotConfig = field(default_factory=RobotConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    reference: ReferenceConfig | None = None
    run: RunConfig = field(default_factory=RunConfig)
    devices: DevicesConfig = field(default_factory=DevicesConfig)
    app: AppConfig = field(default_factory=AppConfig)
    record: RecordConfig = field(default_factory=RecordConfig)
    identified: IdentifiedConfig | None = None     # `identify`'s fit (app.config.identified)



def _validate_slack(cfg: Config) -> None:
    """[sim] tendon_slack_m: one number, or one a tendon."""
    slack = cfg.sim.tendon_slack_m
    if not isinstance(slack, int | float):
        t = cfg.robot.value(0, "tendons")
        _require(len(slack) == cfg.robot.sections and all(len(row) == t for row in slack),
                 "sim.tendon_slack_m", f"one number, or {cfg.robot.sections} lists of {t}")


def validate(cfg: Config, *, need_reference: bool) -> Config:
    """Check values and cross-key consistency. Returns cfg for chaining."""
    validate_robot(cfg.robot)
    validate_camera(cfg.camera)
    validate_sim(cfg.sim, cfg.controller.rate_hz)
    validate_controller(cfg.controller)
    validate_run(cfg.run, cfg.robot)
    validate_devices(cfg.devices, cfg.robot.sections, cfg.controller.rate_hz,
                     cfg.robot.value(0, "tendons"))
    validate_app(cfg.app)
    validate_record(cfg.record)
    _validate_slack(cfg)
    if cfg.identified is not None:
        validate_identified(cfg.identified, cfg.robot.sections, cfg.robot.value(0, "tendons"))
    if need_reference:
        _require(cfg.reference is not None, "reference", "required")
    if cfg.reference is not None:
        if cfg.reference.is_goal:
            validate_goal(cfg.reference)
        else:
            reference_lengths_m(cfg)  # raises with the key on a bad reference
    return cfg
