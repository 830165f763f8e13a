"""Writes RealSense recordings (.db3, rosbag2) through pyrealsense2's own recorder, from frames a
test makes: a software_device with a depth and a colour sensor, each frame pushed as a
software_video_frame (z16 with the depth_units option, bgr8). What it writes plays back through
rs.pipeline + config.enable_device_from_file like a recording from RealSense Viewer."""

from __future__ import annotations

import time

import numpy as np

from core.camera_model import Intrinsics

# A camera half the D435i colour stream's size: recordings of it stay small.
SMALL_CAMERA_TOML = """
[camera]
width = 640
height = 360
fx = 455.0
fy = 455.0
cx = 320.0
cy = 180.0
"""


def write_recording(path, frames, intrinsics: Intrinsics, fps: int = 15,
                    depth_scale_m: float = 0.001) -> int:
    """frames: iterable of (color_bgr (H, W, 3) uint8, depth_raw (H, W) uint16). Returns how
    many frame pairs were written."""
    import pyrealsense2 as rs

    w, h = intrinsics.width, intrinsics.height
    device = rs.software_device()
    depth_sensor = device.add_sensor("Depth")
    color_sensor = device.add_sensor("Color")
    intr = rs.intrinsics()
    intr.width, intr.height = w, h
    intr.fx, intr.fy, intr.ppx, intr.ppy = (intrinsics.fx, intrinsics.fy, intrinsics.cx,
                                            intrinsics.cy)
    intr.model = rs.distortion.none
    intr.coeffs = [0.0] * 5

    def stream(kind, uid, bpp, fmt):
        s = rs.video_stream()
        s.type, s.index, s.uid = kind, 0, uid
        s.width, s.height, s.fps, s.bpp, s.fmt = w, h, fps, bpp, fmt
        s.intrinsics = intr
        return s

    depth_profile = depth_sensor.add_video_stream(stream(rs.stream.depth, 0, 2, rs.format.z16))
    color_profile = color_sensor.add_video_stream(stream(rs.stream.color, 1, 3, rs.format.bgr8))
    depth_sensor.add_read_only_option(rs.option.depth_units, depth_scale_m)
    extrinsics = rs.extrinsics()
    extrinsics.rotation = [1, 0, 0, 0, 1, 0, 0, 0, 1]
    extrinsics.translation = [0, 0, 0]
    depth_profile.register_extrinsics_to(color_profile, extrinsics)
    recorder = rs.recorder(str(path), device)
    depth_sensor.open(depth_profile)
    color_sensor.open(color_profile)
    depth_sensor.start(lambda f: None)
    color_sensor.start(lambda f: None)
    count = 0
    # The recorder stamps each frame with the time it arrived, and playback is paced by those
    # stamps: push the frames at the recorded rate.
    start = time.monotonic()
    for count, (color, depth) in enumerate(frames, start=1):
        time.sleep(max(0.0, start + (count - 1) / fps - time.monotonic()))
        stamp_ms = (count - 1) * 1000.0 / fps
        for sensor, profile, pixels, bpp in ((depth_sensor, depth_profile, depth, 2),
                                             (color_sensor, color_profile, color, 3)):
            frame = rs.software_video_frame()
            frame.pixels = np.ascontiguousarray(pixels)
            frame.stride, frame.bpp = w * bpp, bpp
            frame.timestamp = stamp_ms
            frame.domain = rs.timestamp_domain.hardware_clock
            frame.frame_number = count
            frame.profile = profile.as_video_stream_profile()
            sensor.on_video_frame(frame)
    for sensor in (depth_sensor, color_sensor):
        sensor.stop()
        sensor.close()
    del recorder
    return count


def record_simulated_robot(path, cfg, seconds: float, fps: int = 15,
                           target_lengths_m=None) -> list:
    """A recording of the simulated robot moving from retracted toward target_lengths_m, as the
    simulated camera renders it. Returns the frames written (colour, depth) for comparison."""
    from app.config.robot_model import model_from_config
    from app.control.clock import SimClock
    from app.devices.sim import make_sim_devices

    model = model_from_config(cfg)
    clock = SimClock()
    sim = make_sim_devices(cfg, model, clock.now)
    if target_lengths_m is not None:
        sim.plant.set_setpoint(np.asarray(target_lengths_m, float))
    frames = []
    for k in range(int(round(seconds * fps))):
        clock.sleep_until(k / fps)
        frame = sim.camera.read(1.0)
        frames.append((frame.color_bgr, frame.depth_raw))
    write_recording(path, frames, model.intrinsics, fps, sim.renderer.params.depth_scale_m)
    return frames
