"""[controller]: the servo law, its gain and rate, the speed limit, when a section is settled."""

from __future__ import annotations

from dataclasses import dataclass

from app.config.errors import require as _require
from core.servo.laws import LAWS

MAX_TENDON_SPEED_MPS = 0.2      # a tendon motor faster than this is no soft robot's


@dataclass
class ControllerConfig:
    # The servo law (core.servo.laws): "paper" (the whole shape), "end_effector" (the tip
    # only), "broyden" (model-free, the Jacobian learnt online), "integral" (the paper's law
    # with integral action against friction, backlash and gravity).
    law: str = "paper"
    gain: float = 0.5
    rate_hz: float = 10.0
    max_tendon_speed_mps: float = 0.02
    settle_threshold_px: float = 3.0      # "settled": every section's pixel error below this
    settle_threshold_mm: float = 3.0      # ... and every depth error below this
    # Unsettled, and the error has not fallen by 5 % for this long: the reference is out of
    # reach; the loop holds and names the section.
    stall_timeout_s: float = 4.0



def validate_controller(k: ControllerConfig) -> None:
    _require(k.rate_hz > 0, "controller.rate_hz", "must be > 0")
    _require(1 <= k.rate_hz <= 200, "controller.rate_hz", "must be in [1, 200] Hz")
    _require(k.gain > 0, "controller.gain", "must be > 0")
    # The discrete loop e <- (1 - gain / rate) e overshoots once gain exceeds the rate.
    _require(k.gain <= k.rate_hz, "controller.gain",
             f"must be at most controller.rate_hz ({k.rate_hz:g}): beyond it each step "
             "overshoots the reference")
    _require(0 < k.max_tendon_speed_mps <= MAX_TENDON_SPEED_MPS,
             "controller.max_tendon_speed_mps", f"must be in (0, {MAX_TENDON_SPEED_MPS}] m/s")
    _require(0 < k.settle_threshold_px <= 100, "controller.settle_threshold_px",
             "must be in (0, 100] px")
    _require(k.law in LAWS, "controller.law", f"must be one of {', '.join(LAWS)}")
    _require(0.5 <= k.stall_timeout_s <= 600, "controller.stall_timeout_s",
             "must be in [0.5, 600] s")
    _require(0 < k.settle_threshold_mm <= 100, "controller.settle_threshold_mm",
             "must be in (0, 100] mm")
