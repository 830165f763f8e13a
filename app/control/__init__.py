"""The one control loop and what paces it: the loop (camera -> perception -> state estimate ->
servo law -> limits -> actuator, with its gates, faults and operator queue), the control thread
(the one scheduler: clock, overruns, watchdog, out-of-band Stop), the clocks, real-time
scheduling, the open-loop ramp to a start pose, and the cycle log.

May import: app.config, core, drivers.interfaces. Nothing here opens a device: the devices are
handed in.
"""
