"""The one control loop. The experiment runner, the app's background thread and the task runner all
drive this code; they differ only in the clock (simulated or wall) and in who sends commands.

A cycle: read a frame -> detect markers -> fit PCC arcs (state estimate) -> servo law -> send the
tendon setpoint. Operator commands arrive through a thread-safe queue and are applied at the start
of a cycle; if a batch holds a Stop, the loop ends the cycle holding, whatever else came with it.

Safety: missed_frames_limit reads in a row without a frame (or one from a camera that says its
stream ended), a frame older than max_frame_age_s when it is read (or stamped in the future, or
one already used), a marker lost longer than marker_loss_timeout_s, a device error, a spool turn
that contradicts the camera (app.control.turn_check), or any exception inside the cycle makes the
loop hold the tendons and enter FAULT with the reason; only an operator Start leaves it. If even
the hold fails, the fault says that the robot's state is unknown. A read without a frame, or a
marker missing (or rejected by the plausibility gates), for a shorter time holds the tendons for
that cycle. The speed limit is applied over the time since the last command, never more than one
period's travel. A cycle that sends no command polls the actuator (faults show while idle; a bus
watchdog stays fed). A Stop raises a flag that the cycle in flight checks before it commands.
"""

from __future__ import annotations

import time

import numpy as np

from app.control.cycle_record import CycleRecord, LoopSettings, Mode, with_stop
from app.control.marker_choice import MarkerChoice
from app.control.markerless_observer import MarkerlessObserver
from app.control.moving_reference import Feedforward, MovingReference
from app.control.observation_gate import ObservationGate
from app.control.operator_queue import COMMANDS, OperatorQueue
from app.control.recover_action import recover_servos
from app.control.turn_check import TurnCheck
from core.marker_tracker import MarkerTracker, TrackerSettings
from core.robot_model import RobotModel
from core.servo.laws import LawContext, make_law
from core.stall_watch import StallSettings, StallWatch, cannot_reach
from core.state_estimation import estimate_shape
from drivers.interfaces import Camera, Frame, LatchedFault, TendonActuator

__all__ = ["COMMANDS", "UNKNOWN_STATE", "ControlLoop", "CycleRecord", "LoopSettings", "Mode"]
UNKNOWN_STATE = "the robot's state is unknown"


class ControlLoop:
    """Not thread-safe by itself: one thread calls step(); others talk to it via submit()."""

    def __init__(self, model: RobotModel, camera: Camera, actuator: TendonActuator, clock,
                 settings: LoopSettings):
        self.model = model
        self.camera = camera
        self.actuator = actuator
        self.clock = clock
        self.settings = settings
        self.mode = Mode.IDLE
        self.message: str | None = None
        self.reference: np.ndarray | None = None
        self._feedforward = Feedforward()          # a moving reference's own motion
        self._queue = OperatorQueue()
        n = model.sections
        self._layout = model.markers               # every marker: the sections' own, extras
        m_count = self._layout.count
        self._markers = MarkerChoice(model)        # which marker each section is read from
        # Markerless tracking: each section's tip from the arcs fitted to the body's depth.
        self._markerless = MarkerlessObserver.for_loop(model, settings)
        self._gates = ObservationGate(model, n if settings.markerless else m_count,
                                      settings.depth_range_m, settings.jump_margin_m)
        self._tracker = MarkerTracker(m_count, TrackerSettings(
            full_frame_every=settings.full_frame_every if settings.track_in_windows else 1))
        self._pixel_shift: np.ndarray | None = None   # (N, 2) predicted by the last command
        self._full_frame_search: bool | None = None
        self.bend = model.retracted_bend()
        self._last_seen_s = np.full(n, -np.inf)
        self._last_command_s: float | None = None
        self.stops = 0                       # operator Stops applied so far
        self._last_frame_s: float | None = None     # capture time of the last frame used
        self._measured: np.ndarray | None = None
        self._frame_age_s: float | None = None
        self._missed_frames = 0
        self._law = make_law(settings.law)
        self._law_context = LawContext.of(model, settings.gain)
        self._stall = StallWatch(StallSettings(settings.stall_timeout_s,
                                               settle_px=settings.settle_px,
                                               settle_mm=settings.settle_mm))
        self.turn_check = TurnCheck(settings.check_turns)
        self.slow_operation: str | None = None   # what holds a cycle long on purpose, if any

    # ------------------------------------------------------------ operator side (any thread)

    def submit(self, command: str, payload=None) -> None:
        """Queue a command (app.control.operator_queue): "start", "stop", "set_reference"
        (features (N, 3) or None), "follow_reference" (an app.control.moving_reference
        .MovingReference: no Start needed while running), "fault" (a reason: hold and enter
        FAULT) or "recover" (bring back servos whose hardware error latched: only while not
        running). A Stop also raises a flag that the cycle in flight checks before it sends a
        command."""
        self._queue.submit(command, payload)

    # ------------------------------------------------------------ loop side

    def _apply_commands(self) -> bool:
        """Drain the queue; returns True if a Stop was among the commands."""
        stop = False
        fault = None
        for command, payload in self._queue.drain():
            if command == "stop":
                stop = True
            elif command == "fault":
                fault = fault or str(payload)
            elif command == "set_reference":
                self._set_reference(payload)
            elif command == "follow_reference":
                self._follow(payload)
            elif command == "recover":
                recover_servos(self)
            elif command == "start":
                if payload:                     # overtaken (app.control.operator_queue)
                    self.message = "Start overtaken by a Stop pressed after it: press Start again"
                elif self.reference is None:
                    self.message = "no reference to servo to: set a goal first"
                elif self.turn_check.problem is not None:
                    self.message = f"Start refused: {self.turn_check.problem}"
                else:
                    self.actuator.resume()      # the Stop's latch (drivers.interfaces)
                    self.turn_check.again()
                    self.mode, self.message = Mode.RUNNING, None
                    self._last_command_s = None
                    self._stall.reset()
                    self._law.reset()
                    self._feedforward.restart()
                    # A marker's loss is timed from the start at the earliest: one not in the
                    # first frame (a cable across it) holds, it does not fault at once.
                    self._last_seen_s = np.maximum(self._last_seen_s, self.clock.now())
                    self._missed_frames = 0     # ... and so are reads without a frame
        if stop:
            self.stops += 1
        if fault is not None:
            self._hold(Mode.FAULT, fault)
            return False
        return stop

    def fault(self, reason: str) -> None:
        """On the loop's thread: hold and enter FAULT with the reason (e.g. a listener failed)."""
        self._hold(Mode.FAULT, reason)

    def _set_reference(self, features) -> None:
        self._feedforward.clear()
        if features is None:
            self.reference = None
            if self.mode is Mode.RUNNING:
                self.mode, self.message = Mode.HOLDING, "reference cleared"
            return
        ref = np.asarray(features, float)
        if ref.shape != (self.model.sections, 3) or not np.all(np.isfinite(ref)):
            self.message = f"reference refused: needs finite ({self.model.sections}, 3) features"
            return
        self.reference = ref
        self._stall.reset()
        self._law.reset()

    def _follow(self, moving: MovingReference) -> None:
        """A reference that moves (app.control.moving_reference): the law keeps its state, the
        stall watch starts again (the error need not fall while the goal moves)."""
        problem = moving.problem(self.model.sections, self.model.lengths_shape)
        if problem is not None:
            self.message = f"moving reference refused: {problem}"
            return
        self.reference = np.array(moving.features, float)
        self._feedforward.move_to(moving.lengths_m)
        self._stall.reset()

    def _hold(self, mode: Mode, message: str) -> None:
        """Hold and latch (actuator.stop): no command passes until the operator's Start."""
        self.mode, self.message = mode, message
        try:
            report = self.actuator.stop()
            self._note_report(report)
            found = None if report is None else (report.reason or "").removeprefix("hold; ")
            if found and found != "hold" and found not in message:
                # What the hold found (a servo whose watchdog had tripped) joins the reason.
                self.message = f"{message}; {found}"
        except Exception as exc:  # noqa: BLE001 - report it: the robot's state is unknown
            self.mode = Mode.FAULT
            if UNKNOWN_STATE not in message:
                self.message = (f"{message}; the hold failed too ({type(exc).__name__}: "
                                f"{exc}): {UNKNOWN_STATE}")

    def _note_report(self, report) -> None:
        if report is not None and report.measured_m is not None:
            self._measured = report.measured_m

    def step(self) -> CycleRecord:
        """Run one control cycle now. Never raises: whatever fails becomes FAULT."""
        timings: dict[str, float] = {}
        now = self.clock.now()
        try:
            if self._apply_commands():
                if self.mode is Mode.FAULT:
                    # The fault's reason stays on screen: it is why the robot stopped.
                    self._hold(Mode.FAULT, with_stop(self.message))
                else:
                    self._hold(Mode.HOLDING, "stopped by the operator")
            frame = self.camera.read(self.settings.frame_timeout_s or self.settings.period_s)
            now = self.clock.now()   # after the read: the frame's age is what the law acts on
            return self._cycle(frame, now, timings)
        except Exception as exc:  # noqa: BLE001 - the robot must hold whatever went wrong
            why = f"error in the control loop: {type(exc).__name__}: {exc}"
            # A fault that persists (a dead bus) keeps the message of its first cycle; a latched
            # device error is named whatever came first (Recover is what ends it).
            keep = self.mode is Mode.FAULT and self.message and not (
                isinstance(exc, LatchedFault) and str(exc) not in self.message)
            self._hold(Mode.FAULT, self.message if keep else why)
            return self._record(now, None, np.zeros(self.model.sections, bool), False, timings)

    def _cycle(self, frame: Frame | None, now: float, timings: dict) -> CycleRecord:
        n = self.model.sections
        self._frame_age_s = None
        if frame is None:
            self._missed_frames += 1
            if self.mode is Mode.RUNNING:
                # A driver that knows why its stream ended (unplugged, a replay at its end)
                # says so in `ended`: no point waiting for more.
                ended = getattr(self.camera, "ended", None)
                limit = self.settings.missed_frames_limit
                if ended or self._missed_frames >= limit:
                    self._hold(Mode.FAULT, f"no camera frame: {ended}" if ended else
                               "no camera frame: the camera stopped or is too slow"
                               + (f" ({limit} reads in a row)" if limit > 1 else ""))
                else:
                    self._note_report(self.actuator.hold())
                    self.message = (f"no camera frame ({self._missed_frames} of {limit} "
                                    "allowed in a row): holding this cycle")
            else:
                self._poll()
            return self._record(now, None, np.zeros(n, bool), False, timings)
        self._missed_frames = 0
        age = now - frame.timestamp_s
        self._frame_age_s = age
        repeated = self._last_frame_s is not None and frame.timestamp_s <= self._last_frame_s
        if repeated or age > self.settings.max_frame_age_s \
                or age < -self.settings.future_tolerance_s:
            if age > self.settings.max_frame_age_s:
                why = (f"stale camera frame ({age * 1e3:.0f} ms old, more than "
                       f"{self.settings.max_frame_age_s * 1e3:.0f} ms)")
            elif age < -self.settings.future_tolerance_s:
                why = (f"camera frame stamped {-age * 1e3:.0f} ms in the future: the camera's "
                       "clock is off")
            else:
                why = "the camera gave a frame it gave before: it may have frozen"
            if self.mode is Mode.RUNNING:
                self._hold(Mode.FAULT, why)
            else:
                self._poll()
            return self._record(now, None, np.zeros(n, bool), False, timings)

        self._last_frame_s = frame.timestamp_s
        t0 = time.perf_counter()
        if self._markerless is None:
            obs, est = self._observe_markers(frame, timings)
        else:
            measured = self._measured
            prior = measured if measured is not None and np.all(np.isfinite(measured)) \
                else self.actuator.accepted()
            obs = self._markerless.observe(frame, prior, timings, self._marker_anchors(frame))
            timings["detect"] = (time.perf_counter() - t0) * 1e3    # the markers' search too
            obs = self._gates.apply(obs, frame.timestamp_s, self.bend, self.mode is Mode.RUNNING)
            est = self._markerless.estimate(obs, self.bend)
        self.bend = est.bend
        t2 = time.perf_counter()
        timings["estimate"] = (t2 - t0) * 1e3 - timings["detect"]
        self._last_seen_s[obs.visible] = frame.timestamp_s
        turns_wrong = self.turn_check.check(self.actuator, est.lengths_m, bool(np.all(obs.visible)))

        commanded = False
        if self.mode is Mode.RUNNING:
            lost = ~obs.visible
            lost_for = frame.timestamp_s - self._last_seen_s
            if np.any(lost & (lost_for > self.settings.marker_loss_timeout_s)):
                self._hold(Mode.FAULT, f"{self._lost_what(lost)} lost for more than "
                                       f"{self.settings.marker_loss_timeout_s:g} s")
            elif np.any(lost):
                self._note_report(self.actuator.hold())
                self.message = f"{self._lost_what(lost)} not seen: holding this cycle"
            elif turns_wrong:
                self._hold(Mode.FAULT, turns_wrong)
            else:
                commanded = self._servo(obs, est)
                watched = self._law.watched(n)
                if commanded and self._stall.update(frame.timestamp_s, obs.features[watched],
                                                    self.reference[watched]):
                    self._out_of_reach(obs, est, watched)
        else:
            self._poll()
            if turns_wrong and self.mode is Mode.IDLE and turns_wrong not in (self.message or ""):
                self.message = turns_wrong
        timings["control"] = (time.perf_counter() - t2) * 1e3
        return self._record(now, frame, obs.visible, commanded, timings, obs.features,
                            est.lengths_m, obs.corners)

    def _find_markers(self, frame: Frame, shift_px):
        """Every marker's observation (M): the tracker's windows moved by shift_px (N, 2, the
        last command's predicted motion) or not (None)."""
        found, report = self._tracker.observe(frame.color_bgr, frame.depth_raw,
                                              frame.depth_scale_m, self.model.intrinsics,
                                              shift_px, self._markers.wanted())
        self._pixel_shift = None
        self._full_frame_search = report.full_frame
        return found

    def _observe_markers(self, frame: Frame, timings: dict):
        """The sections' features from the tip markers, and the arcs fitted to them."""
        t0 = time.perf_counter()
        found = self._find_markers(frame, self._pixel_shift)
        gated = self._gates.apply(found, frame.timestamp_s, self.bend, self.mode is Mode.RUNNING)
        obs, offsets = self._markers.per_section(gated)
        timings["detect"] = (time.perf_counter() - t0) * 1e3
        est = estimate_shape(obs.features, obs.visible, self.bend,
                             intrinsics=self.model.intrinsics, base_T_cam=self.model.base_T_cam,
                             tendons=self.model.tendons, marker_offset_m=offsets)
        return self._markers.as_own(obs, est), est

    def _marker_anchors(self, frame: Frame):
        """The markers seen, for markerless tracking to anchor the tips on: (features (N, 3) of
        the marker each section is read from, NaN rows where none; their offsets; every found
        marker's quad (M, 4, 2))."""
        found = self._find_markers(frame, None)
        obs, offsets = self._markers.per_section(found)
        features = np.where(obs.visible[:, None], obs.features, np.nan)
        return features, offsets, found.corners

    def _lost_what(self, lost) -> str:
        return self._gates.lost_what(lost, None if self._markerless is None
                                     else self._markerless.why)

    def _servo(self, obs, est) -> bool:
        """One servo-law command; True if it was sent."""
        now = self.clock.now()
        period = self.settings.period_s
        # The speed limit over the time since the last command, at most one period: a cycle
        # that comes late does not make the tendons faster.
        dt = period if self._last_command_s is None else \
            min(period, max(0.0, now - self._last_command_s))
        if dt <= 0:
            self._poll()
            return False
        step = self._law.step(self._law_context, obs.features, self.reference, est.lengths_m,
                              self.actuator.accepted(), dt, self._feedforward.velocity(dt))
        self._gates.note_step(est.lengths_m, step.sigma_max)
        if step.held:
            self._note_report(self.actuator.hold())
            self.message = "servo law inputs not finite: holding this cycle"
            return False
        if self._queue.stop_flagged:
            return False          # a Stop came during this cycle: it is applied at the next
        report = self.actuator.command(step.setpoint_m)
        self._note_report(report)
        if report.held:
            return False          # a Stop latched the actuator during this cycle
        if report.rejected:
            self._hold(Mode.FAULT, f"actuator refused the command: {report.reason}")
            return False
        # Where the markers should be next frame: the model's image of the commanded motion
        # (an extra marker moves about as its section's own).
        self._pixel_shift = step.feature_velocity[self._layout.sections, :2] * dt
        self._last_command_s = now
        self._feedforward.commanded()
        self.message = None
        return True

    def _out_of_reach(self, obs, est, watched) -> None:
        """The error has stopped falling short of the reference: hold, saying which section
        and what the motors and the image show there."""
        self._hold(Mode.FAULT, cannot_reach(self._stall, obs.features, self.reference, watched,
                                            self.actuator.accepted(), est.lengths_m,
                                            *self.model.stops_m()))

    def _poll(self) -> None:
        self._note_report(self.actuator.poll())

    def _record(self, now, frame, visible, commanded, timings, features=None, lengths=None,
                corners=None):
        n = self.model.sections
        return CycleRecord(
            time_s=now, frame_time_s=None if frame is None else frame.timestamp_s,
            mode=self.mode, message=self.message,
            features=np.full((n, 3), np.nan) if features is None else features,
            visible=visible, reference=None if self.reference is None else self.reference.copy(),
            estimated_lengths_m=(self.model.lengths_from_bend(self.bend)
                                 if lengths is None else lengths),
            estimated_bend=self.bend.copy(), setpoint_m=self.actuator.accepted(),
            commanded=commanded, timings_ms=timings,
            color_bgr=None if frame is None else frame.color_bgr, marker_corners=corners,
            depth_raw=None if frame is None else frame.depth_raw,
            depth_scale_m=None if frame is None else frame.depth_scale_m,
            measured_m=None if self._measured is None else self._measured.copy(),
            frame_age_s=self._frame_age_s, stops=self.stops, rejected=self._gates.rejected,
            rejections=dict(self._gates.rejections),
            full_frame_search=None if frame is None else self._full_frame_search)
