"""A robot's kinematic parameters fitted to its own data: tendon displacements and the tip
positions a tracker (motion capture, a camera) measured with them (`python -m app identify`).

The model is the project's PCC tendon map (core.tendon_routing): each tendon's length is its
length at zero displacement, plus its fitted zero offset, less its displacement (pulled
positive); the sections' bend is the least-squares shape of those lengths; the tip is the end of
the chained arcs, in the tracker's frame through the fitted base pose. Fitted:

  base pose        tracker_T_base: rotation (a rotation vector) and translation
  angle offsets    each section's tendon angles turned by one angle (rad), but the first
                   section's: turning every section's tendons by one angle is turning the
                   base about its axis, which the base pose has already (the gauge: the base
                   frame's x axis is where the first section's angles put it)
  radius gains     each section's eyelet radius times a gain (the effective radius)
  zero offsets     each tendon's length at zero displacement, plus an offset (m)
  marker offset    optionally (fit_marker_offset): where the tracked point sits in the last
                   section's tip frame (a motion-capture marker on a stand-off), else the tip

by robust least squares (scipy.optimize.least_squares, soft L1), within bounds, with each
parameter's standard error from the Jacobian at the solution. Pure numpy/scipy: no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from core.pcc import chain_transforms
from core.tendon_routing import TendonRouting

MAX_ANGLE_OFFSET_RAD = np.deg2rad(30.0)
RADIUS_GAIN_RANGE = (0.5, 1.5)
MAX_ZERO_OFFSET_M = 0.03
MAX_MARKER_OFFSET_M = 0.1


@dataclass(frozen=True)
class Kinematics:
    """The parameters. base_rotvec (3,), base_position_m (3,): tracker_T_base; angle_offsets_rad
    (N,); radius_gains (N,); zero_offsets_m (N, T); marker_offset_m (3,): the tracked point in
    the last tip's frame."""
    base_rotvec: np.ndarray
    base_position_m: np.ndarray
    angle_offsets_rad: np.ndarray
    radius_gains: np.ndarray
    zero_offsets_m: np.ndarray
    marker_offset_m: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @classmethod
    def nominal(cls, sections: int, tendons: int) -> Kinematics:
        return cls(np.zeros(3), np.zeros(3), np.zeros(sections), np.ones(sections),
                   np.zeros((sections, tendons)))

    def vector(self) -> np.ndarray:
        return np.concatenate([self.base_rotvec, self.base_position_m, self.angle_offsets_rad,
                               self.radius_gains, self.zero_offsets_m.ravel(),
                               self.marker_offset_m])

    @classmethod
    def from_vector(cls, x: np.ndarray, sections: int, tendons: int) -> Kinematics:
        n = sections
        return cls(x[0:3].copy(), x[3:6].copy(), x[6:6 + n].copy(), x[6 + n:6 + 2 * n].copy(),
                   x[6 + 2 * n:-3].reshape(n, tendons).copy(), x[-3:].copy())

    def routing(self, drawn: TendonRouting) -> TendonRouting:
        """The drawn routing with these angles and radii."""
        return TendonRouting(
            tuple(r * g for r, g in zip(drawn.radii_m, self.radius_gains, strict=True)),
            tuple(np.asarray(a) + o for a, o in zip(drawn.angles_rad, self.angle_offsets_rad,
                                                     strict=True)),
            drawn.routing)


def predict_tips(kin: Kinematics, drawn: TendonRouting, lengths_at_zero_m: np.ndarray,
                 displacements_m: np.ndarray) -> np.ndarray:
    """The tips (R, 3) m in the tracker's frame for displacements (R, N, T) m (pulled
    positive), lengths_at_zero_m (N, T) the drawn tendons' lengths at zero displacement."""
    lengths = lengths_at_zero_m + kin.zero_offsets_m - np.asarray(displacements_m, float)
    bends = kin.routing(drawn).bend_from_lengths(lengths)               # (R, N, 3)
    poses = np.array([chain_transforms(q)[-1] for q in bends])          # (R, 4, 4)
    tips = poses[:, :3, 3] + poses[:, :3, :3] @ np.asarray(kin.marker_offset_m, float)
    rotation = Rotation.from_rotvec(kin.base_rotvec)
    return rotation.apply(tips) + kin.base_position_m


@dataclass(frozen=True)
class Fit:
    """kinematics: the fitted parameters; standard_errors: the same shape, each parameter's;
    residuals_m (R,): each row's tip error; cost: the robust cost at the solution."""
    kinematics: Kinematics
    standard_errors: Kinematics
    residuals_m: np.ndarray
    cost: float


def fit(drawn: TendonRouting, lengths_at_zero_m: np.ndarray, displacements_m: np.ndarray,
        tips_m: np.ndarray, noise_m: float = 0.001, fit_marker_offset: bool = False) -> Fit:
    """Fit the parameters to rows of displacements (R, N, T) and tracked tips (R, 3) m.
    noise_m: the tracker's noise, where the robust loss turns from quadratic to linear
    (three times it); fit_marker_offset: the tracked point is off the tip (else on it).
    ValueError when there are too few rows for the parameters."""
    d = np.asarray(displacements_m, float)
    tips = np.asarray(tips_m, float)
    n, t = lengths_at_zero_m.shape
    start = Kinematics.nominal(n, t)
    free = np.ones(len(start.vector()), bool)
    free[6] = False                      # the first section's angle offset: the gauge, 0
    free[-3:] = fit_marker_offset
    if 3 * len(tips) < 2 * int(free.sum()):
        raise ValueError(f"{len(tips)} rows for {int(free.sum())} parameters: record at "
                         f"least {int(np.ceil(2 * free.sum() / 3))} poses")
    # The base pose first, from the drawn robot's tips (a rigid fit, Kabsch): a start within
    # the basin of the robust fit, wherever the tracker's frame is.
    drawn_tips = predict_tips(start, drawn, lengths_at_zero_m, d)
    rotation, _ = Rotation.align_vectors(tips - tips.mean(0), drawn_tips - drawn_tips.mean(0))
    position = tips.mean(0) - rotation.apply(drawn_tips.mean(0))
    start = Kinematics(rotation.as_rotvec(), position, start.angle_offsets_rad,
                       start.radius_gains, start.zero_offsets_m)

    def full(x_free):
        x = np.zeros(free.size)
        x[free] = x_free
        return x

    def residuals(x_free):
        kin = Kinematics.from_vector(full(x_free), n, t)
        return (predict_tips(kin, drawn, lengths_at_zero_m, d) - tips).ravel()

    lower = np.concatenate([np.full(3, -2 * np.pi), np.full(3, -np.inf),
                            np.full(n, -MAX_ANGLE_OFFSET_RAD), np.full(n, RADIUS_GAIN_RANGE[0]),
                            np.full(n * t, -MAX_ZERO_OFFSET_M), np.full(3, -MAX_MARKER_OFFSET_M)])
    upper = -lower
    upper[6 + n:6 + 2 * n] = RADIUS_GAIN_RANGE[1]
    lower, upper = lower[free], upper[free]
    x0 = np.clip(start.vector()[free], lower + 1e-12, upper - 1e-12)
    result = least_squares(residuals, x0, bounds=(lower, upper), loss="soft_l1",
                           f_scale=3 * noise_m, x_scale="jac")
    res = result.fun.reshape(-1, 3)
    dof = max(1, result.fun.size - result.x.size)
    jac = result.jac
    try:
        cov = np.linalg.pinv(jac.T @ jac) * float(result.fun @ result.fun) / dof
        errors = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        errors = np.full(result.x.size, np.nan)
    return Fit(Kinematics.from_vector(full(result.x), n, t),
               Kinematics.from_vector(full(errors), n, t), np.linalg.norm(res, axis=1),
               float(result.cost))


def error_figures(errors_m: np.ndarray, robot_length_m: float) -> dict:
    """mean_mm, rms_mm, p95_mm, max_mm and rms_percent (of the robot's length) of (R,) m."""
    e = np.asarray(errors_m, float) * 1e3
    rms = float(np.sqrt(np.mean(e ** 2)))
    return {"mean_mm": float(e.mean()), "rms_mm": rms, "p95_mm": float(np.percentile(e, 95)),
            "max_mm": float(e.max()), "rms_percent": rms / (robot_length_m * 1e3) * 100.0}


def repeatability_floor_m(displacements_m: np.ndarray, tips_m: np.ndarray,
                          tolerance_m: float = 1e-5) -> float | None:
    """The RMS scatter (m) of the tip over rows that repeat the same command (displacements
    equal within tolerance_m), about each group's mean and unbiased (n / (n - 1)): what no
    model of the commands can beat. None when no command is repeated."""
    keys = np.round(np.asarray(displacements_m, float).reshape(len(tips_m), -1) / tolerance_m)
    _, group = np.unique(keys, axis=0, return_inverse=True)
    group = np.ravel(group)
    squares, count = 0.0, 0
    for g in np.unique(group):
        pts = np.asarray(tips_m, float)[group == g]
        if len(pts) < 2:
            continue
        squares += float(np.sum((pts - pts.mean(0)) ** 2)) * len(pts) / (len(pts) - 1)
        count += len(pts)
    return None if count == 0 else float(np.sqrt(squares / count))
