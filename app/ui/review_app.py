"""Review a recorded run in the browser (viser), read-only: `python -m app review DIR/run.mcap`.

The camera image with the overlay the loop drew (/markers), the 3-D scene (the estimated, the
reference and, in simulation, the true backbone from /robot/shape, with the goal and the
obstacles, seen through the recorded camera), the error plot of the whole run with a dot at the
time picked, and the state of that cycle (/servo), at a time picked with a slider or played at
1x or 4x; the events (/events) in a list that jumps to the one picked, and a button to the
first fault.

Nothing here can drive a device: the review opens no configuration and no device, and has none
of the operator app's control, goal, task or recording buttons. The web server follows the
operator app's rules (app.ui.web_access): loopback by default, the token beyond it.
"""

from __future__ import annotations

import math
import sys
import threading
import time

import cv2
import numpy as np
import viser

from app.control.realtime import GIL_SWITCH_INTERVAL_S
from app.runs.recorded_run import RecordedRun
from app.runs.run_mcap import GOAL_COLOR, GOAL_DIAMETER_M
from app.ui.operator_app import check_port_free
from app.ui.overlay import draw_annotations
from app.ui.scene_view import WORLD_T_BASE
from app.ui.web_access import LOOPBACK_HOSTS, AccessPolicy, guarded_server, new_token
from core.camera_model import transform_points
from core.rotations import invert_transform, matrix_to_wxyz
from core.view_geometry import image_plane

SPEEDS = {"1x": 1.0, "4x": 4.0}
PLAY_PERIOD_S = 0.1          # the player shows a cycle every 0.1 s of wall time
STREAM_WIDTH_PX = 960        # images wider than this are halved (as the app streams them)
NO_EVENT = "(pick an event to jump to it)"


class ReviewApp:
    def __init__(self, run: RecordedRun, host: str = "127.0.0.1", port: int = 8080,
                 image_plane_distance_m: float = 1.5):
        sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
        if port != 0:
            check_port_free(host, port)
        self.run = run
        self.access = AccessPolicy(host, None if host in LOOPBACK_HOSTS else new_token())
        self.server = guarded_server(self.access, port=port, label="shapeservo review",
                                     verbose=False)
        self.host, self.port = host, self.server.get_port()
        self.index: int | None = None          # the cycle shown
        self.shown = 0                         # how many cycles have been drawn
        self._show_lock = threading.Lock()     # slider callbacks and the player draw in turn
        self._errors = run.errors_px()        # (K, 2) px: whole shape, end effector
        self._scale = 0.5 if run.intrinsics.width > STREAM_WIDTH_PX else 1.0
        self._build_scene(image_plane_distance_m)
        self._build_gui()
        self._playing = threading.Event()
        self._played_from = 0.0
        self._halt = threading.Event()
        self._player = threading.Thread(target=self._play, name="review-player", daemon=True)
        self._player.start()
        self.show(0)

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        token = "" if self.access.token is None else f"/?token={self.access.token}"
        return f"http://{host}:{self.port}{token}"

    def close(self) -> None:
        self._halt.set()
        self._player.join(2.0)
        self.server.stop()

    # ------------------------------------------------------------------ layout

    def _build_scene(self, distance_m: float) -> None:
        scene = self.server.scene
        scene.set_up_direction("+z")
        intr = self.run.intrinsics
        self._world_T_base = WORLD_T_BASE
        cam = WORLD_T_BASE @ invert_transform(self.run.cam_T_base)
        fov = 2 * math.atan(intr.height / (2 * intr.fy))
        scene.add_camera_frustum("/camera", fov=fov, aspect=intr.width / intr.height, scale=0.06,
                                 thickness=0.002, color=(40, 40, 40),
                                 wxyz=matrix_to_wxyz(cam[:3, :3]), position=cam[:3, 3])
        plane, w_m, h_m = image_plane(cam, intr, distance_m)
        self.image = scene.add_image(
            "/camera_image", np.full((intr.height // 4, intr.width // 4, 3), 90, np.uint8),
            w_m, h_m, format="jpeg", jpeg_quality=80, wxyz=matrix_to_wxyz(plane[:3, :3]),
            position=plane[:3, 3])
        self._lines: dict = {}
        self._goal = None
        for name, (triangles, rgb) in self.run.obstacles.items():
            world = transform_points(self._world_T_base, triangles.reshape(-1, 3))
            scene.add_mesh_simple(f"/obstacle/{name}", world,
                                  np.arange(len(world)).reshape(-1, 3), color=rgb,
                                  opacity=0.5, side="double")
        self.server.initial_camera.position = tuple(cam[:3, 3])
        self.server.initial_camera.look_at = tuple(cam[:3, 3] + cam[:3, 2])
        self.server.initial_camera.up = tuple(-cam[:3, 1])
        self.server.initial_camera.fov = fov

    def _build_gui(self) -> None:
        run, gui = self.run, self.server.gui
        gui.configure_theme(control_width="large", show_share_button=False)
        faults = [e for e in run.events if e.error]
        gui.add_markdown(
            f"**review** of `{run.path.name}` (read-only: no device is connected)  \n"
            f"{len(run.servo)} cycles over {run.duration_s:.1f} s, {len(run.events)} events, "
            f"{len(faults)} faults" + ("" if run.indexed else
                                       "  \nthe file has no index (the run was killed): read "
                                       "to its last complete chunk"))
        step = float(np.median(np.diff(run.times_s))) if len(run.times_s) > 1 else 0.1
        self.slider = gui.add_slider("time (s)", min=0.0, max=max(run.duration_s, step),
                                     step=max(round(step, 3), 0.001), initial_value=0.0)
        self.slider.on_update(lambda _e: self.show(run.index_at(self.slider.value)))
        self.play_button = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY)
        self.pause_button = gui.add_button("Pause", icon=viser.Icon.PLAYER_PAUSE,
                                           disabled=True)
        self.speed = gui.add_dropdown("speed", tuple(SPEEDS), initial_value="1x")
        self.play_button.on_click(lambda _e: self.play())
        self.pause_button.on_click(lambda _e: self.pause())
        labels = [f"{e.time_s:7.2f} s  {'FAULT ' if e.error else ''}{e.text}"[:90]
                  for e in run.events]
        self._event_times = dict(zip(labels, (e.time_s for e in run.events), strict=True))
        self.events = gui.add_dropdown("event", (NO_EVENT, *labels), initial_value=NO_EVENT)
        self.events.on_update(lambda _e: self._jump_to_event())
        self.fault_button = gui.add_button("Jump to the first fault", color="red",
                                           disabled=not faults)
        self.fault_button.on_click(lambda _e: self.jump(faults[0].time_s))
        # The cycles with an error (every marker seen, a reference): uPlot's scales break on
        # an update with NaN in it, so the lost stretches are left out, not plotted as gaps.
        self._plotted = np.flatnonzero(np.all(np.isfinite(self._errors), axis=1))
        t, e = run.times_s[self._plotted], self._errors[self._plotted]
        title = "image error"
        if not len(t):       # no reference all run (a calibration's frames): say so
            t, e = np.zeros(1), np.zeros((1, 2))
            title = "image error: none (no reference in this run)"
        self.plot = gui.add_uplot(
            data=(t, e[:, 0], e[:, 1], e[:, 0]), series=self._series(0),
            title=title, aspect=2.5, scales={"x": viser.uplot.Scale(time=False)})
        self.status = gui.add_markdown("")

    def _series(self, k: int) -> tuple:
        """The plot's series, the dot on the whole shape's error at cycle k (or, while it had
        none, grey at the last it had)."""
        j = int(np.searchsorted(self._plotted, k, side="right")) - 1
        now = j >= 0 and self._plotted[j] == k
        color = "red" if now else "grey"
        return (viser.uplot.Series(label="time (s)"),
                viser.uplot.Series(label="all sections (px)", stroke="black", width=2),
                viser.uplot.Series(label="end effector (px)", stroke="purple", width=2),
                viser.uplot.Series(label="now", stroke=color, width=0, points={
                    "show": True, "size": 10, "fill": color,
                    "filter": (j,) if j >= 0 else ()}))

    # ------------------------------------------------------------------ what the operator does

    def jump(self, time_s: float) -> None:
        """Pause and show the cycle at time_s (the slider follows)."""
        self.pause()
        self.slider.value = min(max(float(time_s), self.slider.min), self.slider.max)
        self.show(self.run.index_at(time_s))

    def play(self) -> None:
        if self.index is not None and self.index >= len(self.run.servo) - 1:
            self.slider.value = 0.0        # at the end: play from the start
        self._played_from = time.monotonic()   # the time before Play is not played
        self._playing.set()
        self.play_button.disabled, self.pause_button.disabled = True, False

    def pause(self) -> None:
        self._playing.clear()
        self.play_button.disabled, self.pause_button.disabled = False, True

    def _jump_to_event(self) -> None:
        picked = self.events.value
        if picked in self._event_times:
            self.jump(self._event_times[picked])

    def _play(self) -> None:
        last = time.monotonic()
        while not self._halt.wait(PLAY_PERIOD_S):
            now = time.monotonic()
            if self._playing.is_set():
                since = max(last, self._played_from)
                t = self.slider.value + (now - since) * SPEEDS[self.speed.value]
                at_end = t >= self.run.duration_s
                try:
                    # its update shows the cycle
                    self.slider.value = round(min(t, self.run.duration_s), 3)
                except Exception as exc:  # noqa: BLE001 - the player must not die with a frame
                    self.status.content = f"**display error:** {exc}"
                if at_end:
                    # After the last cycle is on the slider: a Pause seen means the end shown.
                    self.pause()
            last = now

    # ------------------------------------------------------------------ drawing

    def show(self, k: int) -> None:
        """Draw cycle k: the image with its overlay, the shapes, the state and the plot's dot."""
        with self._show_lock:
            if k == self.index:
                return
            self.index = k
            cycle = self.run.cycle(k)
            if cycle.jpeg is not None:
                img = cv2.imdecode(np.frombuffer(cycle.jpeg, np.uint8), cv2.IMREAD_COLOR)
                if img is not None:
                    img = draw_annotations(img, cycle.overlay, self._scale)
                    self.image.image = img[:, :, ::-1]
            self._show_shapes(cycle.shapes)
            self._show_goal(cycle.goal_base_m)
            self.status.content = self.text(k)
            self.plot.series = self._series(k)
            self.shown += 1

    def _show_shapes(self, shapes: dict) -> None:
        for name in set(self._lines) - set(shapes):
            self._lines.pop(name).remove()
        for name, (points_base, rgb) in shapes.items():
            if len(points_base) < 2:
                continue
            world = transform_points(self._world_T_base, points_base)
            self._lines[name] = self.server.scene.add_spline_catmull_rom(
                f"/shape/{name}", world, thickness=6.0 if name == "estimate" else 3.0,
                thickness_units="screen", color=rgb)

    def _show_goal(self, goal_base_m) -> None:
        if goal_base_m is None:
            if self._goal is not None:
                self._goal.remove()
                self._goal = None
            return
        world = transform_points(self._world_T_base, goal_base_m)
        if self._goal is None:
            self._goal = self.server.scene.add_icosphere(
                "/goal", radius=GOAL_DIAMETER_M / 2, color=GOAL_COLOR[::-1], position=world)
        else:
            self._goal.position = tuple(float(c) for c in world)

    def text(self, k: int) -> str:
        """The state of cycle k, as the operator app's status panel words it."""
        msg, t = self.run.servo[k], self.run.times_s[k]
        visible = msg.get("visible") or []
        lines = [f"**t = {t:.2f} s** (cycle {k + 1} of {len(self.run.servo)})",
                 f"**mode:** {msg.get('mode')}",
                 f"markers seen: {sum(bool(v) for v in visible)} / {len(visible)}"]
        rejected = [f"marker {k}: {r}" for k, r in enumerate(msg.get("rejected") or []) if r]
        if rejected:
            lines.append("markers rejected: " + ", ".join(rejected))
        err_px, err_mm = msg.get("err_px") or [], msg.get("err_mm") or []
        if err_px and all(e is not None for e in err_px + err_mm):
            lines.append(f"error, end effector: {err_px[-1]:.1f} px / {err_mm[-1]:.1f} mm")
            lines.append(f"error, all sections: {np.linalg.norm(err_px):.1f} px / "
                         f"{np.linalg.norm(err_mm):.1f} mm")
        setpoint, measured = msg.get("setpoint_m"), msg.get("measured_m")
        if setpoint:
            lines.append("tendons commanded (mm): " + _lengths(setpoint))
        if measured:
            lines.append("tendons measured (mm): " + _lengths(measured))
        timings = msg.get("timings_ms") or {}
        if timings:
            lines.append("stages (ms): " + ", ".join(f"{name} {ms:.1f}" for name, ms in
                                                     timings.items() if ms is not None))
        if msg.get("message"):
            text = msg["message"]
            lines.append(f"**{text}**" if msg.get("mode") == "fault" else text)
        return "  \n".join(lines)


def _lengths(lengths_m) -> str:
    return " · ".join(" ".join("—" if x is None else f"{1e3 * x:.1f}" for x in section)
                      for section in np.asarray(lengths_m, dtype=object).reshape(
                          len(lengths_m), -1).tolist())
