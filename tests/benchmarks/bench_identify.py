"""Benchmark: `identify` on a real robot's recording and on a simulated one with a known answer
(issue 33), written to tests/benchmarks/results/identify.json for the docs' table.

- real: the Continuum Robotics Lab's FTDCR v4 (tests/data/crl_ftdcr_v4: nine servos' pulls and
  a motion-capture tip), trained on its train.csv and held out on its val.csv, drawn as
  static/robots/niti_three_sections_from_base.toml: inextensible (the robot it is) and, beside
  it, the same robot drawn extensible (the paper's model). The repeatability floor is over rows
  whose servos all read within 0.1 mm (the recording repeats no command exactly).
- simulated: the known-answer recording of tests/app/runs/test_inextensible_identification.py
  (three inextensible sections routed from the base, angles 2-4 deg off, radii 7-9 % off, each
  tendon's slack or pretension, 0.5 mm of noise): the worst error of each recovered parameter.

Prints each figure. Run: `make bench` (or `python tests/benchmarks/bench_identify.py`).
"""

from __future__ import annotations

import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from app.config import load_config  # noqa: E402
from app.config.robot_model import robot_geometry  # noqa: E402
from app.runs.robot_identification import identify  # noqa: E402
from tests.benchmarks.machine_unit import bare_detection_ms  # noqa: E402
from tests.benchmarks.result_files import result_header, write_result  # noqa: E402

CRL = ROOT / "tests" / "data" / "crl_ftdcr_v4"
NITI = ROOT / "static" / "robots" / "niti_three_sections_from_base.toml"
FIGURES = ("mean_mm", "rms_mm", "p95_mm", "max_mm", "rms_percent")


def drawn_extensible(text: str) -> str:
    """The robot file text of the same robot drawn extensible: each section's range up to
    its drawn length (so its zero is the same straight robot)."""
    text = text.replace("extensible = false\n", "")
    return re.sub(r"(?m)^length_m = (.*)\n", r"length_min_m = 0.03\nlength_max_m = \1\n", text)


def real(folder: Path) -> dict:
    extensible = folder / "extensible.toml"
    extensible.write_text(drawn_extensible(NITI.read_text()))
    out = {}
    for name, robot in (("inextensible", NITI), ("extensible", extensible)):
        start = time.perf_counter()
        report = identify(robot, [CRL / "train.csv"], folder / f"{name}.toml",
                          val=[CRL / "val.csv"], fit_marker_offset=True,
                          repeat_tolerance_m=1e-4)
        out[name] = {"train": {k: report["train"][k] for k in FIGURES},
                     "holdout": {k: report["holdout"][k] for k in FIGURES},
                     "floor_mm": report["floor_mm"], "floor_pairs": report["floor_pairs"],
                     "fit_s": time.perf_counter() - start, "rows": report["rows"],
                     "holdout_rows": report["holdout_rows"]}
        print(f"real robot, drawn {name}: held out rms {report['holdout']['rms_mm']:.2f} mm "
              f"({report['holdout']['rms_percent']:.2f} % of the length), train "
              f"{report['train']['rms_mm']:.2f} mm, floor {report['floor_mm']:.2f} mm over "
              f"{report['floor_pairs']} pairs, {out[name]['fit_s']:.1f} s")
    return out


def simulated(folder: Path) -> dict:
    from tests.app.runs import test_inextensible_identification as known

    robot = folder / "robot.toml"
    robot.write_text(known.ROBOT)
    model = robot_geometry(load_config(robot).robot)
    known.write_recording(folder / "train.csv", model, 300, seed=1)
    known.write_recording(folder / "val.csv", model, 80, seed=2)
    start = time.perf_counter()
    report = identify(robot, [folder / "train.csv"], folder / "fitted.toml",
                      val=[folder / "val.csv"])
    p, true = report["parameters"], known.TRUE
    out = {
        "angle_error_deg": float(np.max(np.abs(np.array(p["angle_offsets_deg"]) - np.rad2deg(
            true.angle_offsets_rad - true.angle_offsets_rad[0])))),
        "radius_error_percent": float(np.max(np.abs(np.array(p["tendon_radius_m"])
                                                    / (0.0045 * true.radius_gains) - 1)) * 100),
        "slack_error_mm": float(np.max(np.abs(np.array(p["zero_offsets_mm"])
                                              - true.zero_offsets_m * 1e3))),
        "holdout_rms_mm": report["holdout"]["rms_mm"],
        "noise_rms_mm": float(np.sqrt(3) * known.NOISE_M * 1e3),
        "fit_s": time.perf_counter() - start}
    print(f"simulated, known answer: angles within {out['angle_error_deg']:.3f} deg, radii "
          f"{out['radius_error_percent']:.2f} %, slack {out['slack_error_mm']:.3f} mm; held out "
          f"{out['holdout_rms_mm']:.3f} mm rms against {out['noise_rms_mm']:.3f} mm of noise")
    return out


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        result = {"real": real(Path(tmp)), "simulated": simulated(Path(tmp))}
    path = write_result("identify", {**result_header(bare_detection_ms(frames=10)), **result})
    print(f"wrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
