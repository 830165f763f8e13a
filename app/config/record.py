"""[record]: what run.mcap keeps (app.runs.run_mcap), and whether the app's recordings are
written as LeRobot datasets too."""

from __future__ import annotations

from dataclasses import dataclass

from app.config.errors import require as _require


@dataclass
class RecordConfig:
    depth_hz: float = 2.0        # /camera/depth at most this often (0: none; above the control
                                 # rate: every frame); 1.8 MB a frame raw
    jpeg_quality: int = 80       # /camera/color
    # The app's recordings also as a LeRobot dataset of one episode, in the recording's folder
    # (lerobot/), when each stops (app.runs.lerobot_export; the Record panel's checkbox).
    lerobot: bool = False


MAX_DEPTH_HZ = 90.0             # a RealSense's fastest depth stream


def validate_record(r: RecordConfig) -> None:
    # Above the control rate it means every frame the loop used: nothing to refuse there.
    _require(0 <= r.depth_hz <= MAX_DEPTH_HZ, "record.depth_hz",
             f"must be in [0, {MAX_DEPTH_HZ:g}] Hz: 0 records no depth")
    _require(isinstance(r.jpeg_quality, int) and 1 <= r.jpeg_quality <= 100,
             "record.jpeg_quality", "must be an integer in [1, 100]")
    _require(isinstance(r.lerobot, bool), "record.lerobot", "must be true or false")
