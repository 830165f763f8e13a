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

import os

# numpy's OpenBLAS starts a thread a core on its first call and keeps them spinning after each
# one: on a two-core machine they take the core the camera and run.mcap's writer need, and the
# first SVD of a run took 4 ms of a 3 ms cycle (measured in experiments). Every matrix here is
# small (at most a few dozen rows), where one thread is the fastest anyway. Read by OpenBLAS
# when numpy is first imported, so set here, before any room imports it; an operator's own
# setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
