"""[app]: the operator app's own settings (streaming, the control thread's priority, the files
folder) and the marker-loss timeout the loop applies everywhere."""

from __future__ import annotations

from dataclasses import dataclass

from app.config.errors import require as _require


@dataclass
class AppConfig:
    marker_loss_timeout_s: float = 1.0   # a marker lost longer than this faults the loop
    stream_fps: float = 16.0             # camera image to the browser (>= 15 with margin)
    stream_scale: float = 0.5            # ... at this fraction of the camera's resolution
    image_plane_distance_m: float = 1.5  # the clickable camera image stands behind the robot
    realtime_priority: int = 50          # SCHED_FIFO priority of the control thread; 0: normal
    # The one folder (relative to the working directory) where the browser may have files
    # written: recordings and task files.
    files_folder: str = "runs"



def validate_app(a: AppConfig) -> None:
    _require(0 < a.marker_loss_timeout_s <= 10, "app.marker_loss_timeout_s",
             "must be in (0, 10] s")
    _require(0 < a.stream_fps <= 60, "app.stream_fps", "must be in (0, 60]")
    _require(0.1 <= a.stream_scale <= 1.0, "app.stream_scale", "must be in [0.1, 1]")
    _require(a.image_plane_distance_m > 0, "app.image_plane_distance_m", "must be > 0")
    _require(0 <= a.realtime_priority <= 99, "app.realtime_priority",
             "must be in [0, 99] (0: normal scheduling)")
