"""[camera.markerless]: with `tracking = "markerless"`, which depth points are the robot's body
(core.markerless_fit.MarkerlessSettings) and when a section's fit is trusted
(core.markerless_tracker.TrustSettings). The defaults are the ones measured on the simulated
D435 (README "Markerless tracking"); a lab's robot, thinner or further away, or its camera's
noise may want others."""

from __future__ import annotations

import math
from dataclasses import dataclass

from app.config.errors import require as _require
from core.markerless_fit import MarkerlessSettings
from core.markerless_tracker import TrustSettings


@dataclass
class MarkerlessConfig:
    max_points: int = MarkerlessSettings.max_points      # body points drawn a frame, at most
    gate_m: float = MarkerlessSettings.gate_m            # beyond the predicted tube: not the body
    tip_margin_m: float = MarkerlessSettings.tip_margin_m   # past the end cap: what it holds
    min_points: int = TrustSettings.min_points            # a section trusted with this many
    min_coverage: float = TrustSettings.min_coverage      # ... along this much of it
    max_median_m: float = TrustSettings.max_median_m      # ... this close to its surface
    max_length_error_m: float = TrustSettings.max_length_error_m   # ... and its tendons' length
    max_anchor_gap_m: float = TrustSettings.max_anchor_gap_m       # hybrid: through its marker

    def fit_settings(self) -> MarkerlessSettings:
        return MarkerlessSettings(gate_m=self.gate_m, max_points=self.max_points,
                                  tip_margin_m=self.tip_margin_m)

    def trust(self) -> TrustSettings:
        return TrustSettings(min_points=self.min_points, min_coverage=self.min_coverage,
                             max_median_m=self.max_median_m,
                             max_length_error_m=self.max_length_error_m,
                             max_anchor_gap_m=self.max_anchor_gap_m)


def validate_markerless(m: MarkerlessConfig) -> None:
    key = "camera.markerless."

    def within(name: str, low: float, high: float, unit: str, low_open: bool = True) -> None:
        value = getattr(m, name)
        above = value > low if low_open else value >= low
        ok = math.isfinite(value) and above and value <= high
        bracket = "(" if low_open else "["
        _require(ok, key + name, f"must be in {bracket}{low:g}, {high:g}]{unit}")

    _require(50 <= m.max_points <= 100_000, key + "max_points", "must be in [50, 100000]")
    within("gate_m", 0.0, 0.2, " m")
    within("tip_margin_m", 0.0, 0.1, " m", low_open=False)
    _require(1 <= m.min_points <= m.max_points, key + "min_points",
             f"must be in [1, max_points ({m.max_points})]")
    within("min_coverage", 0.0, 1.0, "", low_open=False)
    within("max_median_m", 0.0, 0.05, " m")
    within("max_length_error_m", 0.0, 0.1, " m")
    within("max_anchor_gap_m", 0.0, 0.05, " m")
