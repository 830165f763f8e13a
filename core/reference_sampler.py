"""Random reachable reference shapes, for the paper's protocol and the convergence sweeps.

A reference is accepted when every tendon's part in every section it runs through is inside
that section's length range (with a margin; routed per section, the parts are the lengths), the
tendons can hold it (the robot's core.reach model, if it has one, with reach_margin_m), every
section's bending angle is at most max_bend_rad, every marker lands inside the image (with a
margin) facing the camera within max_marker_tilt_rad, and the backbone stays below the base.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.camera_model import project, transform_points
from core.pcc import backbone_points, bend_from_arc
from core.robot_model import RobotModel


@dataclass(frozen=True)
class ReferenceSpace:
    robot: RobotModel
    max_bend_rad: float = np.deg2rad(70.0)
    # The simulated 30 mm marker at 0.95 m (the 3-section camera) is lost at about 52 deg.
    max_marker_tilt_rad: float = np.deg2rad(50.0)
    image_margin_px: float = 40.0
    length_margin_m: float = 0.002
    # Inside the robot's reach model (core.reach) by this much: on the Cosserat plant under
    # gravity, references 2-6 mm inside the modelled edge still left a tendon slack (measured
    # by `python -m app compare`), 15-35 mm inside never did.
    reach_margin_m: float = 0.008


def marker_view(bends, space: ReferenceSpace):
    """Pixels (N, 2) of the markers and the angle (N,) between each marker's normal and the
    direction to the camera."""
    centres, tilt = space.robot.marker_view(bends)
    return project(centres, space.robot.intrinsics), tilt


def is_acceptable(lengths_m, bends, space: ReferenceSpace) -> bool:
    robot = space.robot
    rows, where = robot.tendons.parts()
    parts = rows @ np.asarray(bends, float).ravel()
    lo = robot.length_min_m[where] + space.length_margin_m
    hi = robot.length_max_m[where] - space.length_margin_m
    if np.any(parts < lo) or np.any(parts > hi):
        return False
    if robot.reach is not None and np.any(robot.reach.holding_margins_m(
            lengths_m, robot.tendon_radius_m) < space.reach_margin_m):
        return False    # the tendons could not hold it
    if np.any(np.hypot(bends[:, 1], bends[:, 2]) > space.max_bend_rad):
        return False
    uv, tilt = marker_view(bends, space)
    mg = space.image_margin_px
    intr = robot.intrinsics
    if np.any(uv < mg) or np.any(uv[:, 0] > intr.width - mg) or np.any(uv[:, 1] > intr.height - mg):
        return False
    if np.any(tilt > space.max_marker_tilt_rad):
        return False
    pts = backbone_points(bends, 10)
    if np.any(pts[1:, 2] <= 0.0):
        return False  # would fold up above the mounting bar
    centres = transform_points(robot.cam_T_base, pts)
    return bool(np.all(centres[:, 2] > 0.2))


def sample_reference(rng: np.random.Generator, space: ReferenceSpace, *, s_shape: bool = False,
                     near_limit: bool = False, max_tries: int = 10000):
    """A random acceptable reference: returns (tendon lengths (N, T), bends (N, 3)).

    s_shape: consecutive sections bend in opposite directions. near_limit: in each section,
    one tendon's part within 5 mm of the section's range (extensible sections only: the length
    moves every part alike). Sections of fixed length are sampled at their lengths."""
    robot = space.robot
    n = robot.sections
    fixed = robot.fixed_lengths_m
    if near_limit and fixed is not None:
        raise ValueError("near_limit shifts a section's length: its sections' are fixed")
    rows, where = robot.tendons.parts()
    lo_range, hi_range = robot.length_min_m, robot.length_max_m
    for _ in range(max_tries):
        s = (rng.uniform(lo_range + 0.01, hi_range - 0.01, n) if fixed is None
             else np.asarray(fixed, float))
        theta = rng.uniform(0.0, space.max_bend_rad, n)
        phi = rng.uniform(-np.pi, np.pi, n)
        if s_shape:
            phi = phi[0] + np.pi * np.arange(n) + rng.normal(0, 0.15, n)
            theta = np.maximum(theta, 0.25 * space.max_bend_rad)
        bends = bend_from_arc(s, theta / s, phi)
        if near_limit:
            for k in range(n):
                at_max = rng.random() < 0.5
                target = (hi_range[k] - rng.uniform(space.length_margin_m, 0.005) if at_max
                          else lo_range[k] + rng.uniform(space.length_margin_m, 0.005))
                parts = rows[where == k] @ bends.ravel()
                # Shifting the section's length moves every part in it alike; its bend stays.
                bends[k, 0] += target - (parts.max() if at_max else parts.min())
        lengths = robot.lengths_from_bend(bends)
        if is_acceptable(lengths, bends, space):
            return lengths, bends
    raise RuntimeError("no acceptable reference found: is the camera looking at the robot?")
