"""[robot]: the robot's geometry, its markers, its tendons and what they can hold.

A section's geometry is [robot]'s scalar keys unless a `[[robot.section]]` table (one a
section, base first) gives its own: a tapered robot gives each section its radius and length
range. Every section has as many tendons (`tendons`, 3 or 4)."""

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


ROUTINGS = ("per_section", "from_base")
MAX_MARKER_OFFSET_M = 0.2          # a marker on the body, from its section's tip


@dataclass
class SectionConfig:
    """One section's own geometry, `[[robot.section]]`; a key left out is [robot]'s."""

    tendon_radius_m: float | None = None
    length_min_m: float | None = None
    length_max_m: float | None = None
    body_radius_m: float | None = None
    marker_offset_m: list[float] | None = None
    tendons: int | None = None
    tendon_angles_deg: list[float] | None = None
    extensible: bool | None = None
    length_m: float | None = None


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
    # Tendons a section (3 or 4) and their angles about its axis (deg, from the section base's
    # x axis); None: evenly spaced from 90 (3: 90, 210, 330; 4: 90, 180, 270, 0).
    tendons: int = 3
    tendon_angles_deg: list[float] | None = None
    # "per_section": each tendon anchored at its own section's base (a motor per section, the
    # paper's modules); "from_base": every tendon runs from its motor at the robot's base
    # through the sections below its own (its length is the sum of its parts).
    routing: str = "per_section"
    # false: a backbone of fixed length (a NiTi or spring-steel rod with spacer disks), at
    # length_m: pulling every tendon of a section takes up slack and stretches them, and
    # shortens nothing (core.tendon_statics); the model's state is each section's bend
    # (core.tendon_routing's fixed_lengths_m).
    extensible: bool = True
    length_m: float | None = None
    # Fixed lengths only: how far a section may bend (its tendons' parts then range over
    # length_m -+ radius x this), and the pull every tendon keeps at rest (taut, whatever its
    # slack).
    max_bend_deg: float = 90.0
    pretension_m: float = 0.001
    section: list[SectionConfig] = field(default_factory=list)

    def value(self, k: int, name: str):
        """Section k's (0-based) `name`, its own or [robot]'s."""
        own = getattr(self.section[k], name) if self.section else None
        if name == "tendon_angles_deg" and own is None and self.section \
                and self.section[k].tendons is not None:
            return None          # its own tendon count, evenly spaced
        return getattr(self, name) if own is None else own

    def values(self, name: str) -> list:
        """Every section's `name`, base first."""
        return [self.value(k, name) for k in range(self.sections)]

    def key_of(self, k: int, name: str) -> str:
        """The key that gives section k's `name` (for messages)."""
        if self.section and getattr(self.section[k], name) is not None:
            return f"robot.section[{k}].{name}"
        return f"robot.{name}"

    def tendon_angles(self) -> list[list[float]]:
        """Every section's tendon angles in deg."""
        out = []
        for k in range(self.sections):
            angles = self.value(k, "tendon_angles_deg")
            t = self.value(k, "tendons")
            out.append(list(angles) if angles is not None
                       else [90.0 + 360.0 * j / t for j in range(t)])
        return out

    def inextensible_lengths_m(self) -> list[float] | None:
        """Every section's fixed length when none is extensible, None when all are; a mix is
        refused (ConfigError)."""
        flags = self.values("extensible")
        if all(flags):
            return None
        if any(flags):
            _require(False, self.key_of(flags.index(True), "extensible"),
                     "every section extensible or none, so far (a mix is not modelled)")
        return [float(v) for v in self.values("length_m")]

    def length_ranges_m(self) -> tuple[list[float], list[float]]:
        """(low, high) each section's range of its tendons' parts: length_min_m..length_max_m,
        or for fixed lengths length_m -+ tendon_radius_m x max_bend_deg."""
        fixed = self.inextensible_lengths_m()
        if fixed is None:
            return self.values("length_min_m"), self.values("length_max_m")
        reach = [d * math.radians(self.max_bend_deg) for d in self.values("tendon_radius_m")]
        return ([v - r for v, r in zip(fixed, reach, strict=True)],
                [v + r for v, r in zip(fixed, reach, strict=True)])

    @property
    def is_uniform(self) -> bool:
        """Every section has [robot]'s geometry and the paper's three tendons a section."""
        return (not self.section and self.tendons == 3 and self.tendon_angles_deg is None
                and self.routing == "per_section" and self.extensible)



def validate_robot(r: RobotConfig) -> None:
    _require(1 <= r.sections <= 8, "robot.sections", "must be between 1 and 8")
    _require(r.marker_size_m > 0, "robot.marker_size_m", "must be > 0")
    _require(r.routing in ROUTINGS, "robot.routing", f"must be one of {', '.join(ROUTINGS)}")
    _require(not r.section or len(r.section) == r.sections, "robot.section",
             f"give one [[robot.section]] table a section ({r.sections}), or none; "
             f"{len(r.section)} given")
    for k in range(r.sections):
        _validate_section(r, k)
    counts = r.values("tendons")
    _require(len(set(counts)) == 1, r.key_of(counts.index(max(counts)), "tendons"),
             f"every section needs as many tendons (here {', '.join(map(str, counts))}): the "
             "tendon lengths are one row of T a section")
    _validate_extra_markers(r)
    _validate_reach(r)
    fixed = r.inextensible_lengths_m()
    if fixed is not None:
        _require(0 < r.max_bend_deg <= 180, "robot.max_bend_deg", "must be in (0, 180] deg")
        _require(0 <= r.pretension_m <= 0.01, "robot.pretension_m", "must be in [0, 0.01] m")
        _require(r.reach_bend_coupling is None, "robot.reach_bend_coupling",
                 "the reach model is of extensible sections (a section of fixed length keeps "
                 "its length)")
        low, _ = r.length_ranges_m()
        _require(min(low) > 0, "robot.max_bend_deg", "bends a tendon's part below zero length: "
                 "lower it")


def _validate_section(r: RobotConfig, k: int) -> None:
    def key(name):
        return r.key_of(k, name)

    radius, low, high = (r.value(k, n) for n in ("tendon_radius_m", "length_min_m",
                                                 "length_max_m"))
    _require(0 < radius <= 0.2, key("tendon_radius_m"), "must be in (0, 0.2] m")
    _require(0 < low < high, key("length_min_m"),
             f"must be > 0 and below the length_max_m ({high}) of section {k + 1}")
    _require(high <= 1.0, key("length_max_m"), "must be at most 1 m")
    if r.value(k, "extensible"):
        _require(r.value(k, "length_m") is None, key("length_m"),
                 "is the length of an inextensible section (extensible = false); an extensible "
                 "one's range is length_min_m..length_max_m")
    else:
        length = r.value(k, "length_m")
        _require(length is not None,
                 f"robot.section[{k}].length_m" if r.section else "robot.length_m",
                 f"section {k + 1} is inextensible (extensible = false): give its length")
        _require(0 < length <= 1.0, key("length_m"), "must be in (0, 1] m")
    _require(0 < r.value(k, "body_radius_m") <= 0.2, key("body_radius_m"),
             "must be in (0, 0.2] m")
    offset = r.value(k, "marker_offset_m")
    _require(len(offset) == 3, key("marker_offset_m"), "must have 3 numbers")
    # On the body's surface: a 2 m offset put the marker behind the camera (a NaN feature).
    _require(math.hypot(*offset) <= MAX_MARKER_OFFSET_M, key("marker_offset_m"),
             f"must be within {MAX_MARKER_OFFSET_M} m of the section's tip (on its body)")
    tendons = r.value(k, "tendons")
    _require(tendons in (3, 4), key("tendons"), "must be 3 or 4")
    angles = r.value(k, "tendon_angles_deg")
    if angles is not None:
        _require(len(angles) == tendons, key("tendon_angles_deg"),
                 f"needs one angle a tendon ({tendons})")
        spread = np.sort(np.mod(angles, 360.0))
        gaps = np.diff(np.concatenate([spread, [spread[0] + 360.0]]))
        _require(np.min(gaps) > 1.0 and np.max(gaps) < 180.0, key("tendon_angles_deg"),
                 "the tendons must be distinct and surround the axis (every gap between "
                 "neighbours under 180 deg), or some bend could not be pulled")


def _validate_extra_markers(r: RobotConfig) -> None:
    # The detector reads DICT_4X4_50: ids 0..49.
    _require(r.sections + len(r.extra_markers) <= 50, "robot.extra_markers",
             "at most 50 markers in all (the marker dictionary's size)")
    for i, em in enumerate(r.extra_markers):
        key = f"robot.extra_markers[{i}]"
        _require(1 <= em.section <= r.sections, key + ".section",
                 f"must be between 1 and {r.sections}")
        _require(len(em.offset_m) == 3 and all(math.isfinite(v) for v in em.offset_m)
                 and 0 < np.linalg.norm(em.offset_m) <= MAX_MARKER_OFFSET_M, key + ".offset_m",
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
        _require(r.routing == "per_section" and all(a == [90.0, 210.0, 330.0]
                                                    for a in r.tendon_angles()),
                 "robot.reach_bend_coupling", "the reach model holds for three tendons a "
                 "section at 90, 210 and 330 deg, routed per section")
        _require(0 < r.reach_bend_coupling <= 2, "robot.reach_bend_coupling", "must be in (0, 2]")
        _require(r.length_min_m < r.reach_rest_length_m <= 2 * r.length_max_m,
                 "robot.reach_rest_length_m", "must be above robot.length_min_m and at most "
                 "twice robot.length_max_m")
    _require(0 <= r.reach_gravity_coupling_m_per_nm <= 100,
             "robot.reach_gravity_coupling_m_per_nm", "must be in [0, 100] m/(N m)")
    _require(0 <= r.section_mass_kg <= 10, "robot.section_mass_kg", "must be in [0, 10] kg")
