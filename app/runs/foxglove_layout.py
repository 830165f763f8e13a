"""The Foxglove layout for run.mcap and the live view (static/foxglove/shapeservo_layout.json),
built with foxglove-sdk's layout types so that it stays in Foxglove's own format: the camera
image with the overlay (/markers) on it, the 3-D scene (/robot/shape, /tf), the errors and the
tendon lengths against time (/servo), and the events (/events).

    python -m app.runs.foxglove_layout > static/foxglove/shapeservo_layout.json
"""

from __future__ import annotations

import sys

MAX_SECTIONS_PLOTTED = 3
# Four a section: a robot of three tendons a section leaves the fourth series empty.
MAX_TENDONS_PLOTTED = 4


def layout_json(sections: int = MAX_SECTIONS_PLOTTED) -> str:
    from foxglove import layouts as L

    def series(path: str, label: str) -> L.PlotSeries:
        return L.PlotSeries(value=path, label=label, enabled=True, timestamp_method="receiveTime")

    image = L.ImagePanel(title="camera and overlay", config=L.ImageConfig(
        image_mode=L.ImageModeConfig(
            image_topic="/camera/color", calibration_topic="/camera/calibration",
            annotations={"/markers": L.ImageAnnotationSettings(visible=True)})))
    scene = L.ThreeDeePanel(title="shape (base frame)", config=L.ThreeDeeConfig(
        follow_tf="base", topics={"/robot/shape": L.BaseRendererSceneUpdateTopicSettings(
            visible=True)}))
    errors = L.PlotPanel(title="image error per section (px)", config=L.PlotConfig(
        paths=[series(f"/servo.err_px[{k}]", f"section {k + 1}") for k in range(sections)],
        show_legend=True))
    depth_errors = L.PlotPanel(title="depth error per section (mm)", config=L.PlotConfig(
        paths=[series(f"/servo.err_mm[{k}]", f"section {k + 1}") for k in range(sections)],
        show_legend=True))
    lengths = L.PlotPanel(title="commanded tendon lengths (m)", config=L.PlotConfig(
        paths=[series(f"/servo.setpoint_m[{k}][{j}]", f"section {k + 1}, tendon {j + 1}")
               for k in range(sections) for j in range(MAX_TENDONS_PLOTTED)],
        show_legend=False))
    events = L.LogPanel(title="events", config=L.LogConfig(topic_to_render="/events"))

    def column(*panels, weights=None):
        weights = weights or [1] * len(panels)
        return L.SplitContainer(direction="column", items=[
            L.SplitItem(proportion=w, content=p) for p, w in zip(panels, weights, strict=True)])

    content = L.SplitContainer(direction="row", items=[
        L.SplitItem(proportion=2, content=column(image, events, weights=[3, 1])),
        L.SplitItem(proportion=1, content=column(scene, errors, depth_errors, lengths)),
    ])
    return L.Layout(content=content).to_json()


if __name__ == "__main__":
    sys.stdout.write(layout_json() + "\n")
