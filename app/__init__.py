"""shapeservo's application: where the drivers and the core meet.

Rooms, top to bottom (a room imports only the rooms below it):
  cli        the command line, one module per sub-command
  ui         the operator app in the browser, its runtime and panels
  runs       headless experiments, the paper protocol, compare, reach identification, recordings
  tasks      task files, the waypoint sequencer, the headless task runner, a task's objects
  control    the one control loop, the control thread that paces it, clocks, real-time
  devices    the device seam: real or simulated devices from the configuration
  config     the typed configuration (one module per TOML table) and the controller's model
"""
