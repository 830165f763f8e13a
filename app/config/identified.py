"""[identified]: what `python -m app identify` fitted beside the robot's geometry, which the
geometry itself cannot hold: the base pose in the tracker's frame, each tendon's length at zero
displacement, the sign of a pull, and the fit's figures (for `identify --predict`, and for a
reader of the file)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from app.config.errors import require as _require


@dataclass
class IdentifiedConfig:
    tracker_base_position_m: list[float]        # tracker_T_base's translation
    tracker_base_rotvec: list[float]            # ... its rotation, a rotation vector (rad)
    lengths_at_zero_m: list[list[float]]        # a section a list, base first
    pull_sign: float = 1.0                      # +1: a positive displacement pulls
    # The tracked point in the last section's tip frame (a marker on a stand-off); 0: the tip.
    marker_offset_m: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    # Inextensible sections only (core.tendon_statics): each section's bending stiffness over
    # the first's, and the tendons' stiffness k d_1^2 / K_1 (only these ratios shape it).
    bending_stiffness_ratio: list[float] | None = None
    tendon_stiffness_ratio: float | None = None
    train_rms_mm: float | None = None
    holdout_rms_mm: float | None = None
    floor_mm: float | None = None               # the repeatability floor, where measured


def validate_identified(i: IdentifiedConfig, sections: int, tendons: int) -> None:
    for key in ("tracker_base_position_m", "tracker_base_rotvec", "marker_offset_m"):
        value = getattr(i, key)
        _require(len(value) == 3 and all(math.isfinite(float(v)) for v in value),
                 f"identified.{key}", "must be 3 finite numbers")
    rows = i.lengths_at_zero_m
    _require(len(rows) == sections and all(len(r) == tendons for r in rows)
             and all(math.isfinite(float(v)) and v > 0 for r in rows for v in r),
             "identified.lengths_at_zero_m",
             f"must be {sections} lists of {tendons} positive lengths (m)")
    _require(i.pull_sign in (1, -1, 1.0, -1.0), "identified.pull_sign", "must be 1 or -1")
    _require((i.bending_stiffness_ratio is None) == (i.tendon_stiffness_ratio is None),
             "identified.tendon_stiffness_ratio", "give both stiffness ratios, or neither")
    if i.bending_stiffness_ratio is not None:
        _require(len(i.bending_stiffness_ratio) == sections
                 and all(math.isfinite(v) and v > 0 for v in i.bending_stiffness_ratio),
                 "identified.bending_stiffness_ratio",
                 f"must be {sections} positive numbers (the first section's is 1)")
        _require(math.isfinite(i.tendon_stiffness_ratio) and i.tendon_stiffness_ratio > 0,
                 "identified.tendon_stiffness_ratio", "must be a positive number")
