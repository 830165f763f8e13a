"""A robot's kinematic parameters fitted to its own data: tendon displacements and the tip
positions a tracker (motion capture, a camera) measured with them (`python -m app identify`).

Each tendon's length is its length at zero displacement, plus its fitted zero offset, less its
displacement (pulled positive). Two models of the sections:

  extensible    the project's PCC tendon map (core.tendon_routing): the sections' bend and
                length are the least-squares shape of those lengths (the paper's robots)
  inextensible  section_lengths_m given: every section keeps its length and takes the bend of
                least energy its tendons allow (core.tendon_statics): a tendon longer than its
                path is slack and pulls nothing, so a zero offset is the tendon's slack
                (positive) or its pretension (negative); the sections' bending stiffnesses
                relative to the first's and the tendons' relative to that are fitted too

The tip is the end of the chained arcs, in the tracker's frame through the fitted base pose.
Fitted:

  base pose        tracker_T_base: rotation (a rotation vector) and translation
  angle offsets    each section's tendon angles turned by one angle (rad), but the first
                   section's: turning every section's tendons by one angle is turning the
                   base about its axis, which the base pose has already (the gauge: the base
                   frame's x axis is where the first section's angles put it)
  radius gains     each section's eyelet radius times a gain (the effective radius)
  zero offsets     each tendon's length at zero displacement, plus an offset (m)
  stiffnesses      inextensible only: log K_k / K_1 of each section but the first (the gauge:
                   only ratios shape the robot) and log k d_1^2 / K_1 of the tendons
  marker offset    optionally (fit_marker_offset): where the tracked point sits in the last
                   section's tip frame (a motion-capture marker on a stand-off), else the tip

by robust least squares (scipy.optimize.least_squares, soft L1), within bounds, with each
parameter's standard error from the Jacobian at the solution. Pure numpy/scipy: no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from core.pcc import chain_transforms
from core.tendon_routing import TendonRouting
from core.tendon_statics import bend_of_lengths

MAX_ANGLE_OFFSET_RAD = np.deg2rad(30.0)
RADIUS_GAIN_RANGE = (0.5, 1.5)
MAX_ZERO_OFFSET_M = 0.03
MAX_MARKER_OFFSET_M = 0.1
# The tendons' stiffness over the first section's bending stiffness, k d_1^2 / K_1: from
# tendons barely stiffer than the backbone to nearly inextensible ones (a taut tendon then
# holds its path within a few um); the start, 30, is a NiTi rod of 1 mm and a stiff line.
TENDON_STIFFNESS_RANGE = (0.3, 3000.0)
TENDON_STIFFNESS_START = 30.0
MAX_LOG_STIFFNESS_RATIO = np.log(30.0)


def layout(sections: int, tendons: int) -> dict[str, slice]:
    """Where each parameter sits in Kinematics.vector(): base_rotvec, base_position, angles
    (N), gains (N), zeros (N T), bending (N), tendon (one), marker (3)."""
    sizes = {"base_rotvec": 3, "base_position": 3, "angles": sections, "gains": sections,
             "zeros": sections * tendons, "bending": sections, "tendon": 1, "marker": 3}
    out, start = {}, 0
    for name, size in sizes.items():
        out[name] = slice(start, start + size)
        start += size
    return out


@dataclass(frozen=True)
class Kinematics:
    """The parameters. base_rotvec (3,), base_position_m (3,): tracker_T_base; angle_offsets_rad
    (N,); radius_gains (N,); zero_offsets_m (N, T); marker_offset_m (3,): the tracked point in
    the last tip's frame; log_bending_stiffness (N,): log K_k / K_1 (the first 0), and
    log_tendon_stiffness: log k d_1^2 / K_1 (inextensible sections only)."""
    base_rotvec: np.ndarray
    base_position_m: np.ndarray
    angle_offsets_rad: np.ndarray
    radius_gains: np.ndarray
    zero_offsets_m: np.ndarray
    marker_offset_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    log_bending_stiffness: np.ndarray | None = None
    log_tendon_stiffness: float = float(np.log(TENDON_STIFFNESS_START))

    def __post_init__(self):
        if self.log_bending_stiffness is None:
            object.__setattr__(self, "log_bending_stiffness", np.zeros(len(self.radius_gains)))

    @classmethod
    def nominal(cls, sections: int, tendons: int) -> Kinematics:
        return cls(np.zeros(3), np.zeros(3), np.zeros(sections), np.ones(sections),
                   np.zeros((sections, tendons)))

    def vector(self) -> np.ndarray:
        return np.concatenate([self.base_rotvec, self.base_position_m,
                               np.ravel(self.angle_offsets_rad), self.radius_gains,
                               self.zero_offsets_m.ravel(), self.log_bending_stiffness,
                               [self.log_tendon_stiffness], self.marker_offset_m])

    @classmethod
    def from_vector(cls, x: np.ndarray, sections: int, tendons: int) -> Kinematics:
        at = layout(sections, tendons)
        return cls(x[at["base_rotvec"]].copy(), x[at["base_position"]].copy(),
                   x[at["angles"]].copy(),
                   x[at["gains"]].copy(), x[at["zeros"]].reshape(sections, tendons).copy(),
                   x[at["marker"]].copy(), x[at["bending"]].copy(), float(x[at["tendon"]][0]))

    def stiffnesses(self, drawn: TendonRouting) -> tuple[np.ndarray, float]:
        """(K (N,) in units of K_1, k in K_1 / m^2): the statics' stiffnesses, d_1 the first
        section's effective radius (so that a fitted file, which holds that radius as drawn,
        predicts the same)."""
        d_1 = drawn.radii_m[0] * self.radius_gains[0]
        tendon = float(np.exp(self.log_tendon_stiffness)) / d_1 ** 2
        return np.exp(self.log_bending_stiffness), tendon

    def routing(self, drawn: TendonRouting) -> TendonRouting:
        """The drawn routing with these angles and radii."""
        return TendonRouting(
            tuple(r * g for r, g in zip(drawn.radii_m, self.radius_gains, strict=True)),
            tuple(np.asarray(a) + o for a, o in zip(drawn.angles_rad, self.angle_offsets_rad,
                                                     strict=True)),
            drawn.routing)


def predict_tips(kin: Kinematics, drawn: TendonRouting, lengths_at_zero_m: np.ndarray,
                 displacements_m: np.ndarray, section_lengths_m=None) -> np.ndarray:
    """The tips (R, 3) m in the tracker's frame for displacements (R, N, T) m (pulled
    positive), lengths_at_zero_m (N, T) the drawn tendons' lengths at zero displacement;
    section_lengths_m (N,): the sections are inextensible, at these lengths (else None)."""
    lengths = lengths_at_zero_m + kin.zero_offsets_m - np.asarray(displacements_m, float)
    routing = kin.routing(drawn)
    if section_lengths_m is None:
        bends = routing.bend_from_lengths(lengths)                      # (R, N, 3)
    else:
        bending, tendon = kin.stiffnesses(drawn)
        bends, _ = bend_of_lengths(routing, section_lengths_m,
                                   lengths.reshape(len(lengths), -1), bending, tendon)
    poses = np.array([chain_transforms(q)[-1] for q in bends])          # (R, 4, 4)
    tips = poses[:, :3, 3] + poses[:, :3, :3] @ np.asarray(kin.marker_offset_m, float)
    rotation = Rotation.from_rotvec(kin.base_rotvec)
    return rotation.apply(tips) + kin.base_position_m


@dataclass(frozen=True)
class Fit:
    """kinematics: the fitted parameters; standard_errors: the same shape, each parameter's;
    residuals_m (R,): each row's tip error; cost: the robust cost at the solution;
    undetermined: the combinations of parameters the recording does not determine (each a
    tuple of parameter names, parameter_names'), which their standard errors do not show."""
    kinematics: Kinematics
    standard_errors: Kinematics
    residuals_m: np.ndarray
    cost: float
    undetermined: tuple = ()


def parameter_names(sections: int, tendons: int) -> list[str]:
    """Kinematics.vector()'s entries in words, 1-based (layout's order)."""
    at = layout(sections, tendons)
    names = [""] * at["marker"].stop
    for i, axis in enumerate("xyz"):
        names[at["base_rotvec"].start + i] = f"the base's rotation ({axis})"
        names[at["base_position"].start + i] = f"the base's position ({axis})"
        names[at["marker"].start + i] = f"the marker offset ({axis})"
    for k in range(sections):
        names[at["angles"].start + k] = f"section {k + 1}'s angle offset"
        names[at["gains"].start + k] = f"section {k + 1}'s radius"
        names[at["bending"].start + k] = f"section {k + 1}'s bending stiffness"
        for j in range(tendons):
            names[at["zeros"].start + k * tendons + j] = \
                f"section {k + 1} tendon {j + 1}'s zero offset"
    names[at["tendon"].start] = "the tendons' stiffness"
    return names


def undetermined_combinations(jac: np.ndarray, names: list[str],
                              relative: float = 1e-6) -> tuple:
    """The parameter combinations a fit's Jacobian (M, P) leaves flat: its right singular
    vectors whose singular value (the columns scaled to one) is below relative x the largest,
    each as the names (P,) of the parameters with a part of at least 0.2 in it."""
    norms = np.linalg.norm(jac, axis=0)
    scaled = jac / np.where(norms > 0, norms, 1.0)
    _, sv, vt = np.linalg.svd(scaled, full_matrices=False)
    flat = [vt[i] for i in range(len(sv)) if sv[i] < relative * sv[0]]
    flat += [np.eye(len(names))[i] for i in np.flatnonzero(norms == 0)]
    out = []
    for v in _reduced(np.array(flat).reshape(-1, len(names))):
        out.append(tuple(names[j] for j in np.flatnonzero(np.abs(v) >= 0.2 * np.abs(v).max())))
    return tuple(out)


def _reduced(basis: np.ndarray) -> np.ndarray:
    """The reduced row echelon form of a few rows (K, P): the same span, each row as sparse as
    the span allows (a section's common slack apart from the next section's, where the SVD mixes
    them). Written here: a Gauss-Jordan elimination of a handful of rows."""
    rows = basis.copy()
    # A singular vector's parts off the flat combination are rounding (1e-6 of it, or less):
    # not pivots.
    tiny = 1e-3 * (np.abs(rows).max() if rows.size else 1.0)
    rows[np.abs(rows) < tiny] = 0.0
    lead = 0
    for r in range(len(rows)):
        while lead < rows.shape[1] and np.max(np.abs(rows[r:, lead])) < tiny:
            lead += 1
        if lead == rows.shape[1]:
            return rows[:r]
        pivot = r + int(np.argmax(np.abs(rows[r:, lead])))
        rows[[r, pivot]] = rows[[pivot, r]]
        rows[r] /= rows[r, lead]
        for other in range(len(rows)):
            if other != r:
                rows[other] -= rows[other, lead] * rows[r]
        lead += 1
    return rows


def fit(drawn: TendonRouting, lengths_at_zero_m: np.ndarray, displacements_m: np.ndarray,
        tips_m: np.ndarray, noise_m: float = 0.001, fit_marker_offset: bool = False,
        section_lengths_m=None) -> Fit:
    """Fit the parameters to rows of displacements (R, N, T) and tracked tips (R, 3) m.
    noise_m: the tracker's noise, where the robust loss turns from quadratic to linear
    (three times it); fit_marker_offset: the tracked point is off the tip (else on it);
    section_lengths_m (N,): the sections are inextensible, at these lengths (else None).
    ValueError when there are too few rows for the parameters."""
    d = np.asarray(displacements_m, float)
    tips = np.asarray(tips_m, float)
    n, t = lengths_at_zero_m.shape
    at = layout(n, t)
    start = Kinematics.nominal(n, t)
    free = np.ones(len(start.vector()), bool)
    free[at["angles"].start] = False     # the first section's angle offset: the gauge, 0
    free[at["bending"]] = free[at["tendon"]] = section_lengths_m is not None
    free[at["bending"].start] = False    # K_1 / K_1 = 1: only ratios shape the robot
    free[at["marker"]] = fit_marker_offset
    if 3 * len(tips) < 2 * int(free.sum()):
        raise ValueError(f"{len(tips)} rows for {int(free.sum())} parameters: record at "
                         f"least {int(np.ceil(2 * free.sum() / 3))} poses")
    # The base pose first, from the drawn robot's tips (a rigid fit, Kabsch): a start within
    # the basin of the robust fit, wherever the tracker's frame is.
    drawn_tips = predict_tips(start, drawn, lengths_at_zero_m, d, section_lengths_m)
    rotation, _ = Rotation.align_vectors(tips - tips.mean(0), drawn_tips - drawn_tips.mean(0))
    position = tips.mean(0) - rotation.apply(drawn_tips.mean(0))
    start = replace(start, base_rotvec=rotation.as_rotvec(), base_position_m=position)

    def full(x_free):
        x = np.zeros(free.size)          # the fixed parameters are all 0 (see free)
        x[free] = x_free
        return Kinematics.from_vector(x, n, t)

    def residuals(x_free):
        return (predict_tips(full(x_free), drawn, lengths_at_zero_m, d, section_lengths_m)
                - tips).ravel()

    lower, upper = np.full(free.size, -np.inf), np.full(free.size, np.inf)
    for name, (low, high) in {
            "base_rotvec": (-2 * np.pi, 2 * np.pi),
            "angles": (-MAX_ANGLE_OFFSET_RAD, MAX_ANGLE_OFFSET_RAD),
            "gains": RADIUS_GAIN_RANGE, "zeros": (-MAX_ZERO_OFFSET_M, MAX_ZERO_OFFSET_M),
            "bending": (-MAX_LOG_STIFFNESS_RATIO, MAX_LOG_STIFFNESS_RATIO),
            "tendon": tuple(np.log(TENDON_STIFFNESS_RANGE)),
            "marker": (-MAX_MARKER_OFFSET_M, MAX_MARKER_OFFSET_M)}.items():
        lower[at[name]], upper[at[name]] = low, high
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
    names = [name for name, f in zip(parameter_names(n, t), free, strict=True) if f]
    return Fit(full(result.x), full(errors), np.linalg.norm(res, axis=1),
               float(result.cost), undetermined_combinations(jac, names))


def error_figures(errors_m: np.ndarray, robot_length_m: float) -> dict:
    """mean_mm, rms_mm, p95_mm, max_mm and rms_percent (of the robot's length) of (R,) m."""
    e = np.asarray(errors_m, float) * 1e3
    rms = float(np.sqrt(np.mean(e ** 2)))
    return {"mean_mm": float(e.mean()), "rms_mm": rms, "p95_mm": float(np.percentile(e, 95)),
            "max_mm": float(e.max()), "rms_percent": rms / (robot_length_m * 1e3) * 100.0}


def repeated_pairs(displacements_m: np.ndarray, tolerance_m: float = 1e-5) -> np.ndarray:
    """(M, 2) the pairs of rows (i < j) whose displacements (R, N, T) m all agree within
    tolerance_m: the same command, repeated (a servo reads within a tick of it)."""
    d = np.asarray(displacements_m, float).reshape(len(displacements_m), -1)
    if len(d) < 2:
        return np.zeros((0, 2), int)
    return cKDTree(d).query_pairs(tolerance_m, p=np.inf, output_type="ndarray")


def repeatability_floor_m(displacements_m: np.ndarray, tips_m: np.ndarray,
                          tolerance_m: float = 1e-5) -> float | None:
    """The RMS scatter (m) of the tip over rows that repeat the same command (repeated_pairs):
    the root of half the mean square tip difference of the pairs (over a group of exact
    repeats, that is the group's unbiased variance), what no model of the commands can beat.
    A tolerance wider than the servos' reading noise counts the commands' own differences in:
    an upper bound. None when no command is repeated."""
    pairs = repeated_pairs(displacements_m, tolerance_m)
    if not len(pairs):
        return None
    tips = np.asarray(tips_m, float)
    squares = np.sum((tips[pairs[:, 0]] - tips[pairs[:, 1]]) ** 2, axis=1)
    return float(np.sqrt(np.mean(squares) / 2.0))
