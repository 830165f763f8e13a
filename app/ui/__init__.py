"""The operator app in the browser (viser): the app, its runtime without a UI (split by job:
devices and loop, who operates, previews, recording, display history, simulation controls,
files), the 3-D scene, the image overlay, web access; the panels live in ui.panels.

May import: app.runs (the recorder), app.tasks, app.control, app.devices, app.config, core,
drivers.
"""
