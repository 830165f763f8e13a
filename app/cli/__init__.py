"""The command line: `python -m app <command>`, its parser (main) and one module per
sub-command (amorph, calibrate, devices, review; experiment, task, compare, paper and serve are
thin and live in main).

The top floor: may import every other room of app (ui, runs, tasks, control, devices, config),
core and drivers.
"""
