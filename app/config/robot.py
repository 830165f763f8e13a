"""[robot]: the robot's geometry, its markers and what its tendons can hold."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from app.config.errors import require as _require


@dataclass
class ExtraMarker:
    """One more marker on a section's tip, for when its own turns away from the camera. The
    extra markers carry the ids after the sections' own, in the order listed: with 2 sections,
    the first extra marker is id 2, the next id 3."""

    section: int                       # 1-based: the tip it sits on
    offset_m: list[float]              # its centre in the tip frame
    # The way it faces, in the tip frame; None: along offset_m (a marker on the tip ring).
    normal: list[float] | None = None


@dataclass
class RobotConfig:
    sections: int = 2
    tendon_radius_m: float = 0.02
    length_min_m: float = 0.08
    length_max_m: float = 0.20
    body_radius_m: float = 0.025
    marker_size_m: float = 0.03
    # Marker centre in each section's tip frame: on a 10 mm stand-off from the body surface (so
    # that the next section cannot hide it), facing the camera at rest.
    marker_offset_m: list[float] = field(default_factory=lambda: [0.0, 0.035, 0.0])
    extra_markers: list[ExtraMarker] = field(default_factory=list)
    # What the tendons can hold (core.reach): a section's length with every tendon slack, and
    # how far a tendon may be longer than the centreline per m the section is shortened.
    # `python -m app calibrate reach` identifies both from the plant. None: no coupling.
    reach_rest_length_m: float | None = None
    reach_bend_coupling: float | None = None
    reach_gravity_coupling_m_per_nm: float = 0.0   # d L0 / EI: what the weight carried costs
    section_mass_kg: float = 0.0         # one section, weighed (for gravity's part of the reach)



def validate_robot(r: RobotConfig) -> None:
    _require(1 <= r.sections <= 8, "robot.sections", "must be between 1 and 8")
    _require(0 < r.tendon_radius_m <= 0.2, "robot.tendon_radius_m", "must be in (0, 0.2] m")
    _require(0 < r.length_min_m < r.length_max_m, "robot.length_min_m",
             "must be > 0 and below robot.length_max_m")
    _require(r.length_max_m <= 1.0, "robot.length_max_m", "must be at most 1 m")
    _require(r.body_radius_m > 0, "robot.body_radius_m", "must be > 0")
    _require(r.marker_size_m > 0, "robot.marker_size_m", "must be > 0")
    _require(len(r.marker_offset_m) == 3, "robot.marker_offset_m", "must have 3 numbers")
    _validate_extra_markers(r)
    _validate_reach(r)


def _validate_extra_markers(r: RobotConfig) -> None:
    # The detector reads DICT_4X4_50: ids 0..49.
    _require(r.sections + len(r.extra_markers) <= 50, "robot.extra_markers",
             "at most 50 markers in all (the marker dictionary's size)")
    for i, em in enumerate(r.extra_markers):
        key = f"robot.extra_markers[{i}]"
        _require(1 <= em.section <= r.sections, key + ".section",
                 f"must be between 1 and {r.sections}")
        _require(len(em.offset_m) == 3 and all(math.isfinite(v) for v in em.offset_m)
                 and 0 < np.linalg.norm(em.offset_m) <= 0.2, key + ".offset_m",
                 "must be 3 finite numbers, at most 0.2 m from the tip (and not at it)")
        if em.normal is not None:
            _require(len(em.normal) == 3 and all(math.isfinite(v) for v in em.normal)
                     and np.linalg.norm(em.normal) > 1e-6, key + ".normal",
                     "must be a non-zero direction of 3 finite numbers")


def _validate_reach(r: RobotConfig) -> None:
    _require((r.reach_rest_length_m is None) == (r.reach_bend_coupling is None),
             "robot.reach_bend_coupling", "give both reach_rest_length_m and reach_bend_coupling, "
             "or neither")
    if r.reach_bend_coupling is not None:
        _require(0 < r.reach_bend_coupling <= 2, "robot.reach_bend_coupling", "must be in (0, 2]")
        _require(r.length_min_m < r.reach_rest_length_m <= 2 * r.length_max_m,
                 "robot.reach_rest_length_m", "must be above robot.length_min_m and at most "
                 "twice robot.length_max_m")
    _require(0 <= r.reach_gravity_coupling_m_per_nm <= 100,
             "robot.reach_gravity_coupling_m_per_nm", "must be in [0, 100] m/(N m)")
    _require(0 <= r.section_mass_kg <= 10, "robot.section_mass_kg", "must be in [0, 10] kg")
