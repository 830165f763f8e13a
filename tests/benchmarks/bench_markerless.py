"""Benchmark: markerless tracking in bare detections (core.markerless_tracker, what the loop runs
a frame) on the simulated camera at 1280x720 with no markers drawn (issue 22).

For 2 and 3 sections (static/scenarios/{two,three}_sections.toml): on --references sampled
references at rest, a fresh tracker (the fit from the motors' shape) given a prior that bends
10 % too much (the motors' lengths through an eyelet radius 10 % off) and whose sections are
1.5 mm (1 sigma) off in length: the mean distance to the true backbone, the tip's error, the
time a frame and the frames with every section trusted; then --frames frames of a robot moving
at the tendon speed limit, 30 a second, one tracker (each frame from the last fit): the same
figures, p50 and p99 of the time.
Run: `make bench` (or `python tests/benchmarks/bench_markerless.py`).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from app.config import load_config  # noqa: E402
from app.config.robot_model import model_from_config  # noqa: E402
from core.backbone_error import mean_backbone_distance_m  # noqa: E402
from core.markerless_tracker import MarkerlessTracker  # noqa: E402
from core.pcc import backbone_points  # noqa: E402
from core.reference_sampler import ReferenceSpace, sample_reference  # noqa: E402
from drivers.sim.render import RenderParams, SceneRenderer  # noqa: E402
from tests.benchmarks.machine_unit import BareDetection, Units  # noqa: E402
from tests.benchmarks.result_files import result_header, write_result  # noqa: E402

# The prior's section lengths: the motors' mean tendon length is a section's length whatever the
# eyelet radius, but a real section is not quite as long as its tendons (their stretch, the
# body's shear): 1.5 mm of error, drawn a section.
LENGTH_PRIOR_ERROR_M = 0.0015


def errors_mm(estimate, truth) -> tuple[float, float]:
    """(mean backbone distance, tip distance) in mm."""
    a, b = backbone_points(estimate, 20), backbone_points(truth, 20)
    return mean_backbone_distance_m(a, b) * 1e3, float(np.linalg.norm(a[-1] - b[-1])) * 1e3


def bench(scenario: str, references: int, frames: int, bare: BareDetection,
          flying: float = 0.0) -> None:
    model = model_from_config(load_config(ROOT / "static" / "scenarios" / scenario))
    radius = float(model.body_radius_m[0])
    renderer = SceneRenderer(model.intrinsics, model.cam_T_base, model.sections,
                             RenderParams(body_radius_m=radius, draw_markers=False, seed=1,
                                          depth_flying_pixels=flying))
    rng = np.random.default_rng(0)
    space = ReferenceSpace(model)

    def fit(tracker, truth):
        _, depth = renderer.render(truth)
        prior = truth.copy()
        prior[:, 1:] *= 1.1
        prior[:, 0] += rng.normal(0.0, LENGTH_PRIOR_ERROR_M, len(prior))
        t0 = time.perf_counter()
        obs = tracker.observe(depth, 0.001, model.lengths_from_bend(prior))
        return obs.bend, (time.perf_counter() - t0) * 1e3, obs.trusted.all()

    rest = []
    for _ in range(references):
        _, truth = sample_reference(rng, space)
        bend, ms, trusted = fit(MarkerlessTracker(model), truth)   # from the motors' shape
        rest.append((*errors_mm(bend, truth), ms, trusted))
    rest = np.array(rest)
    print(f"{scenario}, {references} references at rest: backbone {rest[:, 0].mean():.2f} mm "
          f"mean ({rest[:, 0].min():.2f}-{rest[:, 0].max():.2f}; issue 22: <= "
          f"{1.5 if model.sections == 2 else 2.5}), tip {np.median(rest[:, 1]):.2f} mm median "
          f"({rest[:, 1].max():.2f} max), {np.median(rest[:, 2]):.0f} ms p50, every section "
          f"trusted in {int(rest[:, 3].sum())}/{len(rest)}")
    lengths, _ = sample_reference(rng, space)
    goal, _ = sample_reference(rng, space)
    tracker, moving = MarkerlessTracker(model), []
    for _ in range(frames):
        lengths = lengths + np.clip(goal - lengths, -0.02 / 30, 0.02 / 30)
        truth = model.bend_from_lengths(lengths)
        estimate, ms, trusted = fit(tracker, truth)
        moving.append((*errors_mm(estimate, truth), ms, trusted))
    moving = np.array(moving[1:])                   # the first frame starts from the prior
    print(f"{scenario}, {frames} frames moving at 30 fps: backbone {moving[:, 0].mean():.2f} mm "
          f"mean ({moving[:, 0].max():.2f} max), tip {np.median(moving[:, 1]):.2f} mm median, "
          f"every section trusted in {int(moving[:, 3].sum())}/{len(moving)}")
    unit = Units(bare.measure())         # the unit now, after the frames: the machine drifts
    print(f"  a frame: p50 {unit(np.percentile(moving[:, 2], 50))}, p99 "
          f"{unit(np.percentile(moving[:, 2], 99))} (issue 22: 33 ms p99); at rest, from the "
          f"motors' shape: p50 {unit(np.median(rest[:, 2]))}")
    return {"references": references, "frames": frames,
            "rest_backbone_mm": float(rest[:, 0].mean()),
            "rest_backbone_max_mm": float(rest[:, 0].max()),
            "rest_trusted": int(rest[:, 3].sum()), "rest_ms_p50": float(np.median(rest[:, 2])),
            "moving_backbone_mm": float(moving[:, 0].mean()),
            "moving_tip_median_mm": float(np.median(moving[:, 1])),
            "moving_trusted": int(moving[:, 3].sum()), "moving_frames": len(moving),
            "frame_ms_p50": float(np.percentile(moving[:, 2], 50)),
            "frame_ms_p99": float(np.percentile(moving[:, 2], 99)), "bd_ms": unit.bare_ms}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--references", type=int, default=8)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--depth-flying-pixels", type=float, default=0.0,
                    help="of the depth edge pixels left with a depth, the fraction with one "
                         "between the edge's sides (a stereo camera's flying pixels)")
    args = ap.parse_args()
    bare = BareDetection()
    print(f"  {Units(bare.measure()).header()}")
    rows = {scenario: bench(scenario, args.references, args.frames, bare,
                            args.depth_flying_pixels)
            for scenario in ("two_sections.toml", "three_sections.toml")}
    if args.depth_flying_pixels == 0.0:          # the README's figures: the default camera
        path = write_result("markerless_tracker", {**result_header(bare.measure()),
                                                   "scenarios": rows})
        print(f"wrote {path.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
