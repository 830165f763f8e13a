"""What the control loop is told (its settings), what state it is in (Mode) and what one cycle
saw and did (CycleRecord): the loop's vocabulary, shared by every scheduler, runner and panel."""

from __future__ import annotations

import dataclasses
import enum
from dataclasses import dataclass, field

import numpy as np

from core.markerless_fit import MarkerlessSettings
from core.markerless_tracker import TrustSettings


class Mode(enum.Enum):
    IDLE = "idle"          # no reference, or never started
    RUNNING = "running"    # servoing to the reference
    HOLDING = "holding"    # stopped by the operator: tendons hold
    FAULT = "fault"        # stopped by the loop itself: tendons hold, operator must Start


@dataclass(frozen=True)
class LoopSettings:
    gain: float = 0.5
    rate_hz: float = 10.0
    marker_loss_timeout_s: float = 1.0
    frame_timeout_s: float | None = None   # None: one control period
    max_frame_age_s: float = 0.15          # capture to use; older frames are not used
    future_tolerance_s: float = 0.005      # a frame stamped later than now by more: clock fault
    depth_range_m: tuple[float, float] = (0.1, 3.0)   # the camera's working range
    jump_margin_m: float = 0.01            # sensor noise allowed beyond the robot's own motion
    track_in_windows: bool = True          # markers searched near their predicted position
    markerless: bool = False               # the tips from arcs fitted to the body's depth
    markerless_fit: MarkerlessSettings = MarkerlessSettings()     # ... which points, and
    markerless_trust: TrustSettings = TrustSettings()             # ... when a section counts
    full_frame_every: int = 150            # ... and in the whole frame this often
    missed_frames_limit: int = 3           # reads in a row with no frame before a fault
    stall_timeout_s: float = 4.0           # the error has not fallen this long: out of reach
    law: str = "paper"                     # core.servo.laws.LAWS
    settle_px: float = 3.0                 # ... unless every section is settled (below both)
    settle_mm: float = 3.0
    check_turns: bool = True               # app.control.turn_check (not on a recording)

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    @classmethod
    def from_config(cls, cfg) -> LoopSettings:
        """The loop's settings from an app.config.Config."""
        cam = cfg.devices.camera
        return cls(gain=cfg.controller.gain, rate_hz=cfg.controller.rate_hz,
                   marker_loss_timeout_s=cfg.app.marker_loss_timeout_s,
                   frame_timeout_s=cam.read_timeout_s, max_frame_age_s=cam.max_frame_age_s,
                   depth_range_m=(cam.min_depth_m, cam.max_depth_m),
                   track_in_windows=cfg.camera.tracking == "windows",
                   markerless=cfg.camera.tracking == "markerless",
                   markerless_fit=cfg.camera.markerless.fit_settings(),
                   markerless_trust=cfg.camera.markerless.trust(),
                   full_frame_every=cfg.camera.full_frame_every,
                   missed_frames_limit=cam.missed_frames_limit,
                   stall_timeout_s=cfg.controller.stall_timeout_s, law=cfg.controller.law,
                   settle_px=cfg.controller.settle_threshold_px,
                   settle_mm=cfg.controller.settle_threshold_mm,
                   check_turns=cam.type != "replay")


@dataclass(frozen=True)
class CycleRecord:
    """What one cycle saw and did. Arrays are (N, 3) unless said otherwise."""

    time_s: float
    frame_time_s: float | None
    mode: Mode
    message: str | None
    features: np.ndarray            # NaN rows for unseen markers
    visible: np.ndarray             # (N,) bool
    reference: np.ndarray | None
    estimated_lengths_m: np.ndarray
    estimated_bend: np.ndarray
    setpoint_m: np.ndarray          # what the actuator accepted this cycle
    commanded: bool                 # a new servo setpoint was sent this cycle
    timings_ms: dict = field(default_factory=dict)   # detect, estimate, control
    color_bgr: np.ndarray | None = None
    # The frame's aligned depth (H, W) z16 and its scale: kept like the colour, for the
    # listeners that record it; those that store records drop both (without_images).
    depth_raw: np.ndarray | None = None
    depth_scale_m: float | None = None
    marker_corners: np.ndarray | None = None          # (N, 4, 2) as detected, NaN if not
    measured_m: np.ndarray | None = None              # tendon lengths the actuator measured
    frame_age_s: float | None = None                  # at the read, against the loop's clock
    stops: int = 0                                    # operator Stops applied so far
    rejected: tuple = ()                              # (N,) why each marker was rejected, or None
    rejections: dict = field(default_factory=dict)    # reason -> markers rejected so far
    full_frame_search: bool | None = None             # markers searched in the whole frame
    # Set by the scheduler (app.control.thread): the step's wall time outside its stages (the
    # camera's read), and the simulated world's step before the cycle (None on hardware).
    read_ms: float | None = None
    sim_ms: float | None = None


def with_stop(message: str | None) -> str:
    """A fault's reason after the operator's Stop: kept, with the Stop noted once."""
    note = "then stopped by the operator"
    if not message:
        return "stopped by the operator"
    return message if message.endswith(f"({note})") else f"{message} ({note})"


def without_images(rec: CycleRecord) -> CycleRecord:
    """The record without its frame's images (for the lists that keep every cycle)."""
    return dataclasses.replace(rec, color_bgr=None, depth_raw=None)
