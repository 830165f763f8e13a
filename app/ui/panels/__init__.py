"""The operator app's panels, one module each: status, goal, control, task, recording, simulation.
Each builds its GUI over app.ui.runtime.OperatorRuntime and refreshes from the loop's latest
cycle.

May import: app.ui (runtime, scene), app.tasks, app.control, app.config, core.
"""
