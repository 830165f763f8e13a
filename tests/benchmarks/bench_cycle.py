"""Benchmark: the time of each stage of one control cycle on a 1280x720 frame, the render time of
the simulated camera, and the speed of a whole experiment against real time.

Pinned to one core (and OpenCV to one thread), as the target says: detection + estimation +
control at most 10 ms p99 on one core; an experiment with images at least 5x real time.
Run: `make bench` (or `python tests/benchmarks/bench_cycle.py [--cycles N]`).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from app.clock import SimClock  # noqa: E402
from app.config import load_config  # noqa: E402
from app.experiment import reference_features, run_experiment  # noqa: E402
from app.model import model_from_config  # noqa: E402
from app.paper_protocol import reference_space  # noqa: E402
from app.sim_devices import make_sim_devices  # noqa: E402
from core.image_jacobian import image_jacobian_blocks  # noqa: E402
from core.perception import make_detector, observe  # noqa: E402
from core.references import sample_reference  # noqa: E402
from core.servo_law import servo_step  # noqa: E402
from core.shape_jacobian import shape_jacobian  # noqa: E402
from core.state_estimation import estimate_shape  # noqa: E402


def pin_to_one_core() -> str:
    try:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
        where = f"core {min(os.sched_getaffinity(0))}"
    except (AttributeError, OSError):
        where = "all cores (affinity not supported)"
    cv2.setNumThreads(1)
    return where


def stats(ms) -> str:
    ms = np.asarray(ms)
    return f"p50 {np.percentile(ms, 50):6.2f} ms   p99 {np.percentile(ms, 99):6.2f} ms"


def bench_stages(scenario: Path, cycles: int) -> None:
    cfg = load_config(scenario, need_reference=True)
    model = model_from_config(cfg)
    ref = reference_features(cfg, model)
    clock = SimClock()
    dev = make_sim_devices(cfg, model, clock.now)
    detector = make_detector()
    rng = np.random.default_rng(0)
    space = reference_space(cfg)
    timing = {k: [] for k in ("render", "detect", "estimate", "jacobians", "law", "total")}
    bend = np.zeros((model.sections, 3))
    for k in range(cycles):
        # A new random reachable, visible shape every cycle, so the frames are not all alike.
        dev.world.reset(sample_reference(rng, space)[0])
        t0 = time.perf_counter()
        frame = dev.camera.read(0.1)
        t1 = time.perf_counter()
        obs = observe(frame.color_bgr, frame.depth_raw, frame.depth_scale_m, model.sections,
                      detector, model.intrinsics)
        t2 = time.perf_counter()
        est = estimate_shape(obs.features, obs.visible, bend, intrinsics=model.intrinsics,
                             base_T_cam=model.base_T_cam, tendon_radius_m=model.tendon_radius_m,
                             marker_offset_m=model.marker_offset_m)
        bend = est.bend
        t3 = time.perf_counter()
        feats = np.where(obs.visible[:, None], obs.features, ref)
        image_jacobian_blocks(feats, model.intrinsics, model.cam_R_base)
        shape_jacobian(est.lengths_m, model.tendon_radius_m, model.marker_offset_m)
        t4 = time.perf_counter()
        servo_step(feats, ref, est.lengths_m, dev.actuator.accepted(),
                   intrinsics=model.intrinsics, cam_R_base=model.cam_R_base,
                   tendon_radius_m=model.tendon_radius_m, marker_offset_m=model.marker_offset_m,
                   gain=0.5, dt_s=0.1, limits=model.limits)
        t5 = time.perf_counter()
        if k < 5:
            continue  # warm-up
        timing["render"].append((t1 - t0) * 1e3)
        timing["detect"].append((t2 - t1) * 1e3)
        timing["estimate"].append((t3 - t2) * 1e3)
        timing["jacobians"].append((t4 - t3) * 1e3)
        timing["law"].append((t5 - t4) * 1e3)   # includes its own Jacobians
        timing["total"].append((t5 - t1) * 1e3)
    print(f"\n{scenario.name}: {model.sections} sections, "
          f"{model.intrinsics.width}x{model.intrinsics.height}, {cycles - 5} cycles")
    print(f"  simulated camera render   {stats(timing['render'])}")
    print(f"  marker detection + depth  {stats(timing['detect'])}")
    print(f"  state estimation          {stats(timing['estimate'])}")
    print(f"  Jacobians (image, shape)  {stats(timing['jacobians'])}")
    print(f"  servo law (with its Jacobians, DLS, limits) {stats(timing['law'])}")
    p99 = np.percentile(timing["total"], 99)
    print(f"  detection + estimation + control: {stats(timing['total'])}   "
          f"target p99 <= 10 ms: {'met' if p99 <= 10 else 'NOT met'}")


def bench_experiment(scenario: Path) -> None:
    cfg = load_config(scenario, need_reference=True)
    m = run_experiment(cfg).metrics
    ratio = m["sim_seconds"] / m["wall_seconds"]
    print(f"  experiment {scenario.name}: {m['sim_seconds']:.0f} s simulated in "
          f"{m['wall_seconds']:.2f} s wall = {ratio:.1f}x real time   "
          f"target >= 5x: {'met' if ratio >= 5 else 'NOT met'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=300)
    args = parser.parse_args()
    print(f"pinned to {pin_to_one_core()}, OpenCV threads: {cv2.getNumThreads()}")
    for name in ("two_sections.toml", "three_sections.toml"):
        scenario = ROOT / "static" / "scenarios" / name
        bench_stages(scenario, args.cycles)
        bench_experiment(scenario)


if __name__ == "__main__":
    main()
