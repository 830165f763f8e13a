"""Tasks: task files, the sequencer that switches waypoints and runs the gripper (shared by the
app and the headless runner), the headless runner, and the simulated objects of a task with
the verdict they give.

May import: app.control, app.devices, app.config, core, drivers.
"""
