"""The configuration: typed (one dataclass per TOML table), loaded from TOML, every unknown key
and invalid value a ConfigError that names the key.

Holds: the tables (robot, camera, sim, controller, reference, run, devices, app_settings),
their composition and validation (schema), strict loading (strict, loading), the controller's
model built from a configuration (robot_model), the configured reference shape
(reference_shape) and obstacle files (obstacles_file).

May import: core and drivers (for their parameter types). The bottom floor of app: it imports no
other room of app.
"""

from app.config.app_settings import AppConfig
from app.config.camera import TRACKING_MODES, CameraConfig
from app.config.controller import MAX_TENDON_SPEED_MPS, ControllerConfig
from app.config.devices import (
    ACTUATOR_TYPES,
    CAMERA_TYPES,
    DYNAMIXEL_BAUDRATES,
    GRIPPER_TYPES,
    ActuatorDeviceConfig,
    CameraDeviceConfig,
    DevicesConfig,
    GripperDeviceConfig,
)
from app.config.errors import ConfigError
from app.config.loading import (
    apply_camera_calibration,
    config_from_dict,
    load_config,
    loads_config,
    resolve_paths,
    to_dict,
)
from app.config.reference import ArcSpec, ReferenceConfig, reference_lengths_m
from app.config.robot import ExtraMarker, RobotConfig
from app.config.run import MAX_DURATION_S, START_MODES, RunConfig
from app.config.schema import Config, validate
from app.config.sim import PLANTS, SimConfig
from app.config.strict import build, read_toml

__all__ = [
    "ACTUATOR_TYPES", "CAMERA_TYPES", "DYNAMIXEL_BAUDRATES", "GRIPPER_TYPES",
    "MAX_DURATION_S", "MAX_TENDON_SPEED_MPS", "PLANTS", "START_MODES", "TRACKING_MODES",
    "ActuatorDeviceConfig", "AppConfig", "ArcSpec", "CameraConfig", "CameraDeviceConfig",
    "Config", "ConfigError", "ControllerConfig", "DevicesConfig", "ExtraMarker",
    "GripperDeviceConfig", "ReferenceConfig", "RobotConfig", "RunConfig", "SimConfig",
    "apply_camera_calibration", "build", "config_from_dict", "load_config", "loads_config",
    "read_toml", "reference_lengths_m", "resolve_paths", "to_dict", "validate",
]
