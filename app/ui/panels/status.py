"""The status panel: mode, control rate, frame age, markers, errors, settled, device health,
the loop's message (a fault in bold), and the image-error plot."""

from __future__ import annotations

import numpy as np
import viser

from app.control.loop import Mode
from core.metrics import error_norms


def _fmt(value) -> str:
    return f"{value:.1f}" if isinstance(value, float) else str(value)


class StatusPanel:
    def __init__(self, gui, runtime):
        self.runtime = runtime
        self.markdown = gui.add_markdown("**mode:** starting")

    def add_plot(self, gui) -> None:
        self.plot = gui.add_uplot(
            data=(np.zeros(1), np.zeros(1), np.zeros(1)),
            series=(viser.uplot.Series(label="time (s)"),
                    viser.uplot.Series(label="all sections (px)", stroke="black", width=2),
                    viser.uplot.Series(label="end effector (px)", stroke="purple", width=2)),
            title="image error", aspect=2.0,
            scales={"x": viser.uplot.Scale(time=False)})

    def refresh(self, status, rec, errors: np.ndarray) -> None:
        if len(errors):
            self.plot.data = (errors[:, 0], errors[:, 1], errors[:, 2])
        self.markdown.content = self.text(status, rec)

    def text(self, status, rec) -> str:
        rt = self.runtime
        k = rt.cfg.controller
        n = rt.model.sections
        age = None if rec.frame_age_s is None else rec.frame_age_s * 1e3
        mode = "fault (the control thread has stopped)" if rt.thread.died else rec.mode.value
        lines = [f"**mode:** {mode}",
                 f"control rate: {status.achieved_rate_hz:.1f} Hz (nominal {k.rate_hz:g} Hz)",
                 f"frame age at the read: {'none' if age is None else f'{age:.0f} ms'}",
                 f"control thread: {rt.thread.scheduling}",
                 "operator: " + ("nobody (press Take control)" if rt.operator is None
                                 else f"client {rt.operator}"),
                 (f"sections tracked from the depth: {int(np.sum(rec.visible))} / {n}"
                  if rt.cfg.camera.tracking == "markerless"
                  else f"markers seen: {int(np.sum(rec.visible))} / {n}")]
        if any(rec.rejections.values()):
            lines.append("markers rejected: " + ", ".join(
                f"{reason} {count}" for reason, count in rec.rejections.items()))
        if not rt.simulated:
            lines += [f"{key}: {_fmt(value)}" for key, value in rt.device_health().items()]
        if rec.reference is not None and np.all(rec.visible):
            norms = error_norms(rec.features[None], rec.reference)
            duv = np.linalg.norm(rec.features[:, :2] - rec.reference[:, :2], axis=1)
            dz = np.abs(np.exp(rec.features[:, 2]) - np.exp(rec.reference[:, 2])) * 1e3
            lines.append(f"error, end effector: {norms['task_px'][0]:.1f} px / "
                         f"{norms['task_mm'][0]:.1f} mm")
            lines.append(f"error, all sections: {norms['config_px'][0]:.1f} px / "
                         f"{norms['config_mm'][0]:.1f} mm")
            settled = np.all(duv < k.settle_threshold_px) and np.all(dz < k.settle_threshold_mm)
            if settled and rec.mode in (Mode.RUNNING, Mode.HOLDING):
                lines.append("**✔ settled** (every section within "
                             f"{k.settle_threshold_px:g} px and {k.settle_threshold_mm:g} mm)")
        if rec.message:
            lines.append(f"**{rec.message}**" if rec.mode is Mode.FAULT else rec.message)
        if rt.thread.stuck:
            lines.append(f"**{rt.thread.stuck}**")
        if rt.thread.died:
            lines.append(f"**fault: the control thread has stopped ({rt.thread.died}); the "
                         "robot holds and nothing servos it: save what you need and restart "
                         "the app**")
        problem = rt.recording_problem()
        if problem:
            lines.append(f"**recording: {problem}**")
        if rec.mode is Mode.FAULT:
            lines.append("The robot holds. Press **Start** to resume"
                         + (" (**Recover** first: a servo's hardware error latched)."
                            if "hardware error" in (rec.message or "") else "."))
        return "  \n".join(lines)
