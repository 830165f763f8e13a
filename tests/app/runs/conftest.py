"""Helpers shared by the runs tests."""


METRIC_KEYS = {"converged", "steady_state", "rise_time_s", "settling_time_s", "overshoot_percent",
               "truth", "cycle_ms", "cycles", "markers_lost", "sim_seconds", "wall_seconds"}
