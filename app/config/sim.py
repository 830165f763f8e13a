"""[sim] and [sim.cosserat]: the simulated robot and camera, and what a lab's hardware adds."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from app.config.errors import require as _require
from drivers.sim.cosserat_params import CosseratParams

PLANTS = ("pcc", "cosserat")


@dataclass
class SimConfig:
    # The simulated robot: "pcc", the controller's own model with a radius error and a lag
    # (drivers.sim.pcc_plant); "cosserat", a soft rod with tendons and gravity
    # (drivers.sim.cosserat_plant, needs the cosserat extra: pip install -e '.[cosserat]').
    plant: str = "pcc"
    cosserat: CosseratParams = field(default_factory=CosseratParams)
    seed: int = 0
    tendon_radius_error: float = 0.10
    actuator_time_constant_s: float = 0.3
    image_noise_std: float = 2.0
    depth_subpixel_std: float = 0.08
    depth_dropout: float = 0.01
    # Of the depth edge pixels that keep a depth, the fraction with one between the edge's two
    # sides (a stereo camera's flying pixels, off the body's silhouette).
    depth_flying_pixels: float = 0.0
    gravity_sag: float = 0.0
    # The true camera differs from the configured one by this much (calibration must find it):
    # a translation in the camera frame, and x-y-z angles applied on the left of the rotation.
    camera_position_error_m: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    camera_rotation_error_deg: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    # What a lab's hardware adds (all off here; static/scenarios/realistic_*.toml turns them on):
    motor_deadband_m: float = 0.0        # friction: a motor stops this close to its setpoint
    tendon_backlash_m: float = 0.0       # play between a motor's spool and its tendon
    camera_latency_s: float = 0.0        # capture to delivery
    camera_jitter_s: float = 0.0         # a further delay, uniform in [0, jitter], per frame
    camera_drop_rate: float = 0.0        # fraction of reads that get no frame
    marker_occlusion_rate: float = 0.0   # fraction of frames in which a cable crosses a marker
    body_occlusion_rate: float = 0.0     # ... in which a cable crosses the body (markerless)
    # False: the simulated robot carries no markers ([camera] tracking = "markerless" servoes on
    # its depth; any other tracking then sees no marker and holds, as with every marker lost).
    draw_markers: bool = True
    # A robot of fixed-length sections (robot.extensible = false) on the PCC plant: the
    # backbone's E I and the tendons' stiffness (drivers.sim.pcc_plant, core.tendon_statics);
    # and each tendon's slack, its length beyond its motor's, one number for all or a list a
    # section (on the Cosserat plant too, every robot's).
    backbone_bending_stiffness_nm2: float = 2.45e-3
    tendon_stiffness_n_per_m: float = 1.0e4
    tendon_slack_m: float | list[list[float]] = 0.0



def validate_sim(s: SimConfig, rate_hz: float) -> None:
    """rate_hz: the control rate (the camera's delays must fit in one period)."""
    _require(0 <= s.seed < 2**31, "sim.seed", "must be in [0, 2^31)")
    _require(-0.5 < s.tendon_radius_error < 1.0, "sim.tendon_radius_error",
             "must be in (-0.5, 1.0)")
    _require(s.actuator_time_constant_s >= 0, "sim.actuator_time_constant_s", "must be >= 0")
    _require(0 <= s.image_noise_std <= 50, "sim.image_noise_std", "must be in [0, 50] grey levels")
    _require(0 <= s.depth_subpixel_std <= 2, "sim.depth_subpixel_std", "must be in [0, 2] px")
    _require(0 <= s.depth_dropout < 0.5, "sim.depth_dropout", "must be in [0, 0.5)")
    _require(0 <= s.depth_flying_pixels <= 1, "sim.depth_flying_pixels", "must be in [0, 1]")
    _require(0 <= s.gravity_sag < 1, "sim.gravity_sag", "must be in [0, 1)")
    _require(s.plant in PLANTS, "sim.plant", f"must be one of {', '.join(PLANTS)}")
    _require(0 <= s.motor_deadband_m <= 0.01, "sim.motor_deadband_m", "must be in [0, 0.01] m")
    _require(0 <= s.tendon_backlash_m <= 0.01, "sim.tendon_backlash_m", "must be in [0, 0.01] m")
    _require(s.camera_latency_s >= 0 and s.camera_jitter_s >= 0, "sim.camera_latency_s",
             "latency and jitter must be >= 0")
    _require(rate_hz <= 0 or s.camera_latency_s + s.camera_jitter_s < 1.0 / rate_hz,
             "sim.camera_latency_s",
             "latency + jitter must be below one control period (the simulated camera cannot "
             "capture before the last command)")
    _require(0 <= s.camera_drop_rate < 0.5, "sim.camera_drop_rate", "must be in [0, 0.5)")
    _require(0 <= s.body_occlusion_rate <= 1.0, "sim.body_occlusion_rate", "must be in [0, 1]")
    _require(0 <= s.marker_occlusion_rate < 0.5, "sim.marker_occlusion_rate",
             "must be in [0, 0.5)")
    _require(len(s.camera_position_error_m) == 3, "sim.camera_position_error_m",
             "must have 3 numbers")
    _require(len(s.camera_rotation_error_deg) == 3, "sim.camera_rotation_error_deg",
             "must have 3 numbers")
    _require(math.isfinite(s.backbone_bending_stiffness_nm2)
             and 0 < s.backbone_bending_stiffness_nm2 <= 10,
             "sim.backbone_bending_stiffness_nm2", "must be in (0, 10] N m^2")
    _require(math.isfinite(s.tendon_stiffness_n_per_m) and 0 < s.tendon_stiffness_n_per_m <= 1e7,
             "sim.tendon_stiffness_n_per_m", "must be in (0, 1e7] N/m")
    slack = s.tendon_slack_m
    values = [slack] if isinstance(slack, int | float) else [v for row in slack for v in row]
    _require(all(math.isfinite(v) and -0.005 <= v <= 0.01 for v in values), "sim.tendon_slack_m",
             "every slack must be in [-0.005, 0.01] m (negative: shorter than its motor holds)")
    _validate_cosserat(s.cosserat)


def _validate_cosserat(c: CosseratParams) -> None:
    key = "sim.cosserat."
    _require(4 <= c.elements_per_section <= 100, key + "elements_per_section",
             "must be between 4 and 100")
    # 2e-4 s already gives wrong tendon tensions (the servo's damping on a light node).
    _require(0 < c.time_step_s <= 1.5e-4, key + "time_step_s", "must be in (0, 1.5e-4] s")
    for name in ("axial_stiffness_n", "bending_stiffness_nm2", "shear_stiffness_n",
                 "torsional_stiffness_nm2", "mass_per_section_kg", "servo_stiffness_n_per_m"):
        _require(math.isfinite(getattr(c, name)) and getattr(c, name) > 0, key + name,
                 "must be > 0")
    for name in ("gravity_mps2", "damping_per_s", "servo_damping_ns_per_m", "settle_s"):
        _require(math.isfinite(getattr(c, name)) and getattr(c, name) >= 0, key + name,
                 "must be >= 0")
    stiff, damp = c.servo_step_numbers()
    _require(stiff <= 0.5, key + "servo_stiffness_n_per_m",
             f"too stiff for time_step_s (sqrt(k/m) dt = {stiff:.2f} > 0.5, m the lightest "
             "node's mass): lower it or the time step")
    _require(damp <= 0.15, key + "servo_damping_ns_per_m",
             f"too high for time_step_s (c dt / m = {damp:.2f} > 0.15, m the lightest node's "
             "mass): the tensions would chatter")

