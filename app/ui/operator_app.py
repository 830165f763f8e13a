"""The operator app in the browser (viser): the live camera image with overlays, the 3-D scene
(estimated shape as a tube, the camera and its clickable image, the reference ghost, the goal),
goal setting by a click on the image or a 3-D gizmo, preview, Start and Stop, live status.

It composes app.ui.runtime.OperatorRuntime (devices, loop, thread, recorder: no viser) with the
scene (app.ui.scene_view) and the panels (status, goal, control, task, recording, simulation; the
simulation panel only on simulated devices), as viser's examples build GUIs. Buttons are
enabled by the mode.

Threads: the control thread owns the loop and the devices; viser callbacks run in viser's thread
pool and only solve previews (pure functions), update scene handles (thread-safe) and queue
commands; a UI thread streams the image and the status. Nothing here blocks the control loop,
and Stop goes through the same queue, where it always wins. Where Linux permits, the control
thread runs SCHED_FIFO (app.realtime_priority) and the app's other threads SCHED_FIFO at
priority 1, so that a browser on the same PC delays neither.
"""

from __future__ import annotations

import errno
import socket
import sys
import threading
import time

from app.config import Config, ConfigError
from app.control.loop import Mode
from app.control.realtime import (
    GIL_SWITCH_INTERVAL_S,
    UI_THREAD_PRIORITY,
    threads_started_here_realtime,
)
from app.ui.overlay import draw_overlay
from app.ui.panels.control import ControlPanel
from app.ui.panels.goal import GoalPanel
from app.ui.panels.jog import JogPanel
from app.ui.panels.recording import RecordingPanel
from app.ui.panels.simulation import SimulationPanel
from app.ui.panels.status import StatusPanel
from app.ui.panels.task import TaskPanel
from app.ui.runtime import OperatorRuntime
from app.ui.scene_view import WORLD_T_BASE, SceneView
from app.ui.web_access import LOOPBACK_HOSTS, AccessPolicy, guarded_server, new_token

__all__ = ["WORLD_T_BASE", "OperatorApp", "check_port_free"]


def check_port_free(host: str, port: int) -> None:
    """viser silently moves to the next port when one is taken; refuse instead. On loopback
    both families are checked: a second app on ::1 beside one on 127.0.0.1 would be a second
    controller of the same robot."""
    if host in LOOPBACK_HOSTS:
        addresses = [("127.0.0.1", socket.AF_INET), ("::1", socket.AF_INET6)]
    else:
        addresses = [(host, socket.AF_INET6 if ":" in host else socket.AF_INET)]
    for address, family in addresses:
        try:
            s = socket.socket(family)
        except OSError:
            continue   # no IPv6 on this machine
        with s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind((address, port))
            except OSError as exc:
                if exc.errno == errno.EADDRNOTAVAIL:   # the family has no loopback here
                    continue
                raise ConfigError(f"--port: {address}:{port} is not free "
                                  f"({exc.strerror})") from exc


class OperatorApp:
    def __init__(self, cfg: Config, host: str = "127.0.0.1", port: int = 8080, task=None):
        """task: an app.tasks.task_file.Task whose objects (on a table) and waypoints to load."""
        self.cfg = cfg
        # The UI's threads (streaming, viser's server) hand the GIL to the control thread within
        # a millisecond of its asking, not CPython's default 5 ms.
        sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
        if port != 0:
            check_port_free(host, port)
        self.runtime = OperatorRuntime(cfg, task)
        # The web server's threads and the streaming thread share the GIL with the control
        # thread, so they run real-time too, below it (see app.control.realtime).
        ui_priority = UI_THREAD_PRIORITY if cfg.app.realtime_priority else 0
        # Beyond loopback every request needs the token printed at start-up; everywhere, a page
        # from another origin is refused (app.ui.web_access).
        self.access = AccessPolicy(host, None if host in LOOPBACK_HOSTS else new_token())
        try:
            with threads_started_here_realtime(ui_priority):
                self.server = guarded_server(self.access, port=port, label="shapeservo",
                                             verbose=False)
        except BaseException:
            self.runtime.devices.close()
            raise
        if port != 0 and self.server.get_port() != port:
            self.server.stop()
            self.runtime.devices.close()
            raise ConfigError(f"--port: {port} is not free")
        self.port = self.server.get_port()
        self.host = host
        self.frames_streamed = 0
        self._alert: str | None = None         # the fault or stall every client was told of
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(self._on_disconnect)
        self._halt = threading.Event()
        self.scene = SceneView(self.server, self.model, cfg.app.image_plane_distance_m)
        gui = self.server.gui
        # No share button: it would open a public tunnel to a program that moves a robot.
        gui.configure_theme(control_width="large", show_share_button=False)
        self.status = StatusPanel(gui, self.runtime)
        self.goal = GoalPanel(gui, self.runtime, self.scene)
        self.control = ControlPanel(gui, self.runtime, self.goal,
                                    lambda: self.task_panel.stop())
        self.status.add_plot(gui)
        self.jog = JogPanel(gui, self.runtime, self.goal)
        self.task_panel = TaskPanel(self.runtime, gui, task)
        self.recording = RecordingPanel(gui, self.runtime)
        self.simulation = SimulationPanel(gui, self.runtime) if self.runtime.simulated else None
        self.thread.add_listener(self.task_panel.on_cycle)
        self.runtime.start_thread()
        self._ui_thread = threading.Thread(target=self._ui_loop, name="ui-stream", daemon=True)
        with threads_started_here_realtime(ui_priority):
            self._ui_thread.start()

    # What the runtime holds, for those who hold the app.
    @property
    def thread(self):
        return self.runtime.thread

    @property
    def devices(self):
        return self.runtime.devices

    @property
    def model(self):
        return self.runtime.model

    @property
    def preview(self):
        return self.runtime.preview

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        token = "" if self.access.token is None else f"/?token={self.access.token}"
        return f"http://{host}:{self.port}{token}"

    def preview_pixel(self, uv):
        return self.goal.preview_pixel(uv)

    def start(self) -> None:
        self.control.start()

    def stop(self) -> None:
        self.control.stop()

    def toggle_recording(self) -> dict | None:
        return self.recording.toggle()

    def close(self) -> str | None:
        """Write a recording, hold the robot, close the devices and the server. Returns why the
        last hold failed, or None."""
        self._halt.set()
        self._ui_thread.join(2.0)
        failed = self.runtime.close()
        self.server.stop()
        return failed

    # ------------------------------------------------------------------ streaming

    def _ui_loop(self) -> None:
        period = 1.0 / self.cfg.app.stream_fps
        next_t = time.monotonic()
        while not self._halt.is_set():
            next_t += period
            try:
                self._refresh()
            except Exception as exc:  # noqa: BLE001 - the stream must not die with one frame
                self.status.markdown.content = f"**display error:** {exc}"
            time.sleep(max(0.0, next_t - time.monotonic()))
            next_t = max(next_t, time.monotonic() - period)

    def _alert_text(self, rec) -> str | None:
        if self.thread.stuck:
            return self.thread.stuck
        return rec.message if rec is not None and rec.mode is Mode.FAULT else None

    def _notify(self, clients, text: str) -> None:
        for client in clients:
            client.add_notification("Fault: the robot holds", text, color="red",
                                    with_close_button=True)

    def _on_disconnect(self, client) -> None:
        if self.runtime.client_gone(client.client_id):
            self._notify(self.server.get_clients().values(),
                         f"client {client.client_id}, the operator, disconnected: the robot "
                         "holds. Press Take control to operate.")

    def _on_connect(self, client) -> None:
        rec = self.thread.latest().record
        text = self._alert_text(rec)
        if text:
            self._notify([client], text)

    def _refresh(self) -> None:
        status = self.thread.latest()
        rec = status.record
        text = self._alert_text(rec)
        if text and text != self._alert:
            self._notify(self.server.get_clients().values(), text)
        self._alert = text
        if rec is None:
            return
        trajectory, errors = self.runtime.history(rec)
        preview = self.runtime.preview
        if rec.color_bgr is not None:
            img = draw_overlay(
                rec.color_bgr, self.model, corners=rec.marker_corners,
                estimated_bend=rec.estimated_bend,
                trajectories=trajectory if rec.mode is not Mode.IDLE else None,
                reference=rec.reference if rec.reference is not None else
                (preview.solution.features if preview else None),
                goal_pixel=preview.goal_pixel if preview else None,
                preview_bend=preview.solution.bend if preview else None,
                scale=self.cfg.app.stream_scale)
            self.scene.image.image = img[:, :, ::-1]
            self.frames_streamed += 1
            self.runtime.add_video_frame(img)
        self.scene.show_estimate(rec.estimated_bend)
        self.scene.show_objects(self.runtime.world_objects())
        self.status.refresh(status, rec, errors)
        self.control.refresh(rec.mode)
        if self.simulation is not None:
            self.simulation.refresh(rec.mode)
        self.task_panel.refresh()
