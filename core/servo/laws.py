"""The servo laws the loop can run, `[controller] law = ...`, side by side. Each turns the same
inputs (features, reference, the shape the image shows, the setpoint in force) into a tendon
velocity that goes through the same speed and length limits (core.servo.limits.finish_step): every
law's setpoints are finite, inside the stops and within the speed limit, and any non-finite
input holds.

- "paper": the paper's whole-shape 2-1/2-D law, v = -gain J_shape^+ J_img'^+ (f - f*).
- "end_effector": the ViSP-style end-effector 2-1/2-D servo, the same law on the tip's
  features only: v = -gain (J_img',N J_shape,N)^+ (f_N - f*_N), the redundancy resolved by the
  minimum-norm velocity. The other sections go where they go.
- "broyden": model-free. The map from tendon velocities to marker point velocities (camera
  frame) is estimated online by Broyden's rank-one update from the motion the image shows after
  each command, v = -gain J_est^+ (p - p*), p the markers' 3-D points from the features. Only
  its first estimate comes from the model (at the start); the camera's calibration turns
  features into points.
- "integral": ours. The paper's law with integral action on the point error. The paper's law
  integrates its velocity into the setpoint, so a constant offset (friction, backlash, a wrong
  tendon radius) already leaves no steady-state error; a constant drift (a tendon creeping or
  slipping on its spool, a slowly moving target) leaves drift / gain, which the integral
  removes. Anti-windup: the integral grows only near the reference (every point within
  integrate_within_m) while the command is at neither the speed limit nor a length stop, and
  it is bounded. Far from the reference it is the paper's law, so the transient is the
  paper's.

Four tendons a section (or any more than three) leave tendon motions that change no shape
(core.tendon_routing's null space). Every law's velocity is the minimum-norm one, which has no
part there; the setpoint's own part there (left by a length stop that clipped one tendon and
not its antagonist) is brought back to zero at the law's gain: each tendon is then as long as
its path in the model, none longer (slack) and none shorter (pulling against the others).
Sections of fixed length have such motions with three tendons too (a section's tendons pulled
together bend nothing): there the setpoint's part is held against the shape the image shows
(LawContext.take_up), every tendon taut.

A reference that moves (Follow mode, a timed trajectory) gives every law its own motion as a
feedforward: feedforward_mps (N, T), the reference's tendon lengths' change since the last command
over the time step, is added to the law's velocity before the limits. A law's feedback alone
lags a goal moving at v by v / gain (19 mm at 9.4 mm/s and the default gain of 0.5); with the
feedforward the lag is the loop's own delay, about a cycle's motion.

Every law is an object with state (reset at every start and reference) and no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.camera_model import Intrinsics, points_from_features
from core.image_jacobian import image_jacobian_blocks, solve_blocks
from core.robot_model import RobotModel
from core.servo.limits import (
    Damping,
    ServoStep,
    TendonLimits,
    dls_pinv_with_singular_values,
    finish_step,
    held_step,
)
from core.tendon_routing import TendonRouting

LAWS = ("paper", "end_effector", "broyden", "integral")


@dataclass(frozen=True)
class LawContext:
    """What every law is given: the camera, the model's tendon map and markers, the gain and
    the limits."""

    intrinsics: Intrinsics
    cam_R_base: np.ndarray
    tendons: TendonRouting
    marker_offset_m: np.ndarray      # (3,) or (N, 3)
    gain: float
    limits: TendonLimits
    damping: Damping = field(default_factory=Damping)

    @classmethod
    def of(cls, model: RobotModel, gain: float, **kwargs) -> LawContext:
        """The context of a model's robot and camera, with its limits and marker offsets."""
        return cls(model.intrinsics, model.cam_R_base, model.tendons, model.marker_offset_m,
                   gain, model.limits, **kwargs)

    def shape_jacobian(self, lengths_m) -> np.ndarray:
        """J_shape (3N, N T) at the shape the tendon lengths (N, T) hold."""
        return self.tendons.shape_jacobian(lengths_m, self.marker_offset_m)

    def taut(self, raw_mps: np.ndarray, previous_m: np.ndarray,
             estimated_m: np.ndarray | None = None) -> np.ndarray:
        """raw plus the motion that takes the setpoint's part in the null space (pretension,
        four tendons a section) back to its rest at the gain (the module's docstring); for
        sections of fixed length, estimated_m (the lengths of the shape the image shows) given,
        take_up's."""
        null = self.tendons.null_space_basis
        if not null.shape[1]:
            return raw_mps
        if self.tendons.is_fixed_length and estimated_m is not None:
            return raw_mps + self.gain * self.take_up(previous_m, estimated_m).reshape(
                raw_mps.shape)
        drift = null @ (null.T @ np.asarray(previous_m, float).ravel()
                        - self.tendons.rest_null_m())
        return raw_mps - self.gain * drift.reshape(raw_mps.shape)

    def take_up(self, previous_m, estimated_m) -> np.ndarray:
        """(sum T_i,) m: the motion, in the null space, of each section's own tendons
        together toward the rest pretension, but no further than keeps every one of them
        taut on the shape the image shows. A fixed-length robot's tendons stretch, so its
        bends fall short of the model's, and an antagonist paid out by the model's amount
        goes slack: a section left with one taut tendon bends only toward it. Taut here: the
        setpoint no longer than the observed shape's length (which is its path less the
        pretension pull), so a slack tendon is taken up by pulling its section's tendons in."""
        prev = np.asarray(previous_m, float).ravel()
        gap = np.asarray(estimated_m, float).ravel() - prev     # > 0: taut by this much more
        rest = self.tendons.lengths(np.zeros((self.tendons.sections, 3)))
        section = self.tendons.section_of_tendon()
        shift = np.zeros_like(prev)
        for k in range(self.tendons.sections):
            mine = section == k
            # Toward rest (on average over the section's tendons), but not past the point
            # where the least taut one would go slack; pulled in where one is slack already.
            shift[mine] = min(float(np.mean(rest[mine] - prev[mine])), float(gap[mine].min()))
        null = self.tendons.null_space_basis
        return null @ (null.T @ shift)


def _inputs(ctx: LawContext, features, reference, lengths_m, previous_m, dt_s: float):
    """(f, f_ref, lengths, previous) as float arrays, or None when any is not usable (NaN,
    inf, a non-finite gain, no time step): every law then holds."""
    arrays = tuple(np.asarray(a, float) for a in (features, reference, lengths_m, previous_m))
    usable = all(np.all(np.isfinite(a)) for a in arrays) and np.isfinite(ctx.gain) and dt_s > 0
    if usable:
        # log Z finite is not enough: the image Jacobian needs a depth Z = e^(log Z) that is
        # itself finite and non-zero (a log Z of 1e6 made its blocks singular).
        with np.errstate(over="ignore", under="ignore"):
            depth = np.exp(arrays[0].reshape(-1, 3)[:, 2])
        usable = bool(np.all(np.isfinite(depth) & (depth > 0)))
    return arrays if usable else None


def _fed_forward(raw_mps: np.ndarray, feedforward_mps) -> np.ndarray:
    """raw plus the moving reference's own velocity (N, T), where there is one."""
    return raw_mps if feedforward_mps is None else raw_mps + np.asarray(feedforward_mps, float)


class PaperLaw:
    name = "paper"

    def reset(self) -> None:
        pass

    def watched(self, sections: int) -> np.ndarray:
        """(N,) bool: the sections whose features this law servoes (the loop's stall watch
        looks at these only)."""
        return np.ones(sections, bool)

    def step(self, ctx: LawContext, features, reference, lengths_m, previous_m,
             dt_s: float, feedforward_mps=None) -> ServoStep:
        inputs = _inputs(ctx, features, reference, lengths_m, previous_m, dt_s)
        if inputs is None:
            return held_step(previous_m, ctx.limits)
        f, f_ref, lengths, prev = inputs
        blocks = image_jacobian_blocks(f, ctx.intrinsics, ctx.cam_R_base)
        j_shape = ctx.shape_jacobian(lengths)
        j_pinv, singular = dls_pinv_with_singular_values(j_shape, ctx.damping)
        error = solve_blocks(blocks, f - f_ref)
        raw = _fed_forward(ctx.taut(self.shape_velocity(ctx, j_pinv, error, dt_s)
                                    .reshape(prev.shape), prev, lengths), feedforward_mps)
        step = finish_step(raw, prev, dt_s, ctx.limits, blocks, j_shape, singular)
        self.after(step, error, dt_s)
        return step

    def shape_velocity(self, ctx, j_pinv, error, dt_s) -> np.ndarray:
        return -ctx.gain * (j_pinv @ error)

    def after(self, step: ServoStep, error, dt_s: float) -> None:
        pass


class IntegralLaw(PaperLaw):
    """The paper's law plus integral action, v = -gain J^+ (eps + ki I), dI/dt = eps."""

    name = "integral"

    def __init__(self, integral_gain_per_s: float = 0.4, max_integral_m_s: float = 0.01,
                 integrate_within_m: float = 0.005):
        self.ki = integral_gain_per_s
        self.max_integral = max_integral_m_s
        self.within = integrate_within_m
        self.reset()

    def reset(self) -> None:
        self.integral = None
        self._frozen = False

    def shape_velocity(self, ctx, j_pinv, error, dt_s) -> np.ndarray:
        if self.integral is None or self.integral.shape != error.shape:
            self.integral = np.zeros_like(error)
        near = np.max(np.linalg.norm(error.reshape(-1, 3), axis=1)) < self.within
        if near and not self._frozen:   # anti-windup: near, and inside every limit
            per_point = (self.integral + error * dt_s).reshape(-1, 3)
            norms = np.linalg.norm(per_point, axis=1, keepdims=True)
            per_point *= np.minimum(1.0, self.max_integral / np.maximum(norms, 1e-12))
            self.integral = per_point.reshape(-1)
        return -ctx.gain * (j_pinv @ (error + self.ki * self.integral))

    def after(self, step: ServoStep, error, dt_s: float) -> None:
        self._frozen = step.speed_scale < 1.0 or step.at_length_limit


class EndEffectorLaw:
    """The 2-1/2-D servo of the end effector alone (the classic visual servo)."""

    name = "end_effector"

    def reset(self) -> None:
        pass

    def watched(self, sections: int) -> np.ndarray:
        return np.arange(sections) == sections - 1

    def step(self, ctx: LawContext, features, reference, lengths_m, previous_m,
             dt_s: float, feedforward_mps=None) -> ServoStep:
        inputs = _inputs(ctx, features, reference, lengths_m, previous_m, dt_s)
        if inputs is None:
            return held_step(previous_m, ctx.limits)
        f, f_ref, lengths, prev = inputs
        blocks = image_jacobian_blocks(f, ctx.intrinsics, ctx.cam_R_base)
        j_shape = ctx.shape_jacobian(lengths)
        singular = np.linalg.svd(j_shape, compute_uv=False)
        j_tip = j_shape[-3:]                                   # (3, N T): the tip's point
        j_pinv, _ = dls_pinv_with_singular_values(j_tip, ctx.damping)
        error = solve_blocks(blocks[-1:], (f - f_ref)[-1:])
        raw = _fed_forward(ctx.taut((-ctx.gain * (j_pinv @ error)).reshape(prev.shape), prev,
                                    lengths), feedforward_mps)
        return finish_step(raw, prev, dt_s, ctx.limits, blocks, j_shape, singular)


class BroydenLaw:
    """Model-free: J_est (3N, N T) from tendon velocities to camera-frame point velocities,
    corrected after every command by Broyden's update
        J += alpha (dp - J dl) dl^T / (dl^T dl),
    dl the change of the setpoint in force, dp the change of the points the image shows."""

    name = "broyden"
    MIN_STEP_M = 2e-4        # smaller motions are below the image's noise: no update
    watched = PaperLaw.watched

    def __init__(self, alpha: float = 0.1):
        self.alpha = alpha
        self.reset()

    def reset(self) -> None:
        self.jacobian = None
        self._last = None          # (points (3N,), setpoint in force (3N,))

    def step(self, ctx: LawContext, features, reference, lengths_m, previous_m,
             dt_s: float, feedforward_mps=None) -> ServoStep:
        inputs = _inputs(ctx, features, reference, lengths_m, previous_m, dt_s)
        if inputs is None:
            return held_step(previous_m, ctx.limits)
        f, f_ref, lengths, prev = inputs
        points = points_from_features(f, ctx.intrinsics).reshape(-1)
        target = points_from_features(f_ref, ctx.intrinsics).reshape(-1)
        # The jump gate and the window tracker need the model's marker speed bound: computed,
        # but never used for the command.
        j_model = ctx.shape_jacobian(lengths)
        singular = np.linalg.svd(j_model, compute_uv=False)
        n = len(f)
        rot = np.kron(np.eye(n), ctx.cam_R_base)               # base -> camera, per point
        if self.jacobian is None:
            self.jacobian = rot @ j_model                      # the only use of the model
        elif self._last is not None:
            dp = points - self._last[0]
            dl = prev.reshape(-1) - self._last[1]
            if np.linalg.norm(dl) > self.MIN_STEP_M:
                self.jacobian = self.jacobian + self.alpha * np.outer(
                    dp - self.jacobian @ dl, dl) / (dl @ dl)
        if not np.all(np.isfinite(self.jacobian)):
            self.reset()
            return held_step(prev, ctx.limits)
        j_pinv, _ = dls_pinv_with_singular_values(self.jacobian, ctx.damping)
        raw = _fed_forward(ctx.taut((-ctx.gain * (j_pinv @ (points - target)))
                                    .reshape(prev.shape), prev), feedforward_mps)
        blocks = image_jacobian_blocks(f, ctx.intrinsics, ctx.cam_R_base)
        # Its own prediction, in base-frame point velocities for finish_step's J_img'.
        predict = rot.T @ self.jacobian
        step = finish_step(raw, prev, dt_s, ctx.limits, blocks, predict, singular)
        self._last = (points, prev.reshape(-1).copy())
        return step


def make_law(name: str):
    """A fresh law by its `[controller] law` name."""
    laws = {"paper": PaperLaw, "end_effector": EndEffectorLaw, "broyden": BroydenLaw,
            "integral": IntegralLaw}
    if name not in laws:
        raise ValueError(f"unknown servo law {name!r}: one of {', '.join(LAWS)}")
    return laws[name]()
