"""Headless runs and what they write: one experiment, the paper protocol, the comparison of servo
laws, the reach identification sweep, their results and plots, and the recorder the app uses.

May import: app.control, app.devices, app.config, core, drivers.
"""
