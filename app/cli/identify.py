"""`python -m app identify`: fit a robot file to a recording of tendon pulls and tracked tips,
or predict the tips of a fitted one (app.runs.robot_identification)."""

from __future__ import annotations

import json
from pathlib import Path

from app.config import ConfigError


def add_identify_parser(sub) -> None:
    ident = sub.add_parser(
        "identify", help="fit the robot's kinematic parameters (base pose, tendon angles and "
                         "radii, zero offsets; for sections of fixed length, each tendon's "
                         "slack and the stiffness ratios) to recorded tendon pulls and "
                         "tracked tips")
    ident.add_argument("--robot", type=Path, required=True, metavar="ROBOT.toml",
                       help="the drawn robot (fitting), or the fitted one (--predict)")
    ident.add_argument("--data", type=Path, nargs="+", metavar="CSV",
                       help="recordings: a column a tendon (servo_<id>_mm or s<k>_t<j>_mm), "
                            "tip_x, tip_y, tip_z (mm), optionally pattern_label; or a "
                            "simulated experiment's folder (its motors and true tips)")
    ident.add_argument("--out", type=Path, required=True,
                       help="the fitted robot file (its report beside it, .report.json), or "
                            "with --predict the CSV of predicted tips")
    split = ident.add_mutually_exclusive_group()
    split.add_argument("--holdout", type=float, default=0.2,
                       help="the fraction of rows held out for the held-out error (default 0.2)")
    split.add_argument("--val", type=Path, nargs="+", metavar="CSV",
                       help="held-out recordings instead of --holdout")
    ident.add_argument("--pull-sign", type=float, choices=(1.0, -1.0), default=1.0,
                       help="-1: a positive displacement pays the tendon out")
    ident.add_argument("--predict", type=Path, nargs="+", metavar="CSV",
                       help="write the tips the fitted --robot predicts for these rows")
    ident.add_argument("--seed", type=int, default=0, help="the hold-out split's seed")
    ident.add_argument("--fit-marker-offset", action="store_true",
                       help="the tracked point is off the tip (a marker on a stand-off): fit "
                            "where it is in the last section's tip frame")
    ident.add_argument("--repeat-tolerance-mm", type=float, default=0.01, metavar="MM",
                       help="rows whose displacements all agree within this repeat a command, "
                            "for the repeatability floor (default 0.01; a servo's reading "
                            "noise: a wider one counts the commands' differences in)")
    ident.add_argument("--json", action="store_true",
                       help="print the report's figures as JSON (train, holdout, floor_mm)")
    ident.set_defaults(func=identify_command)


def identify_command(args) -> int:
    from app.runs.robot_identification import identify, predict

    if args.predict:
        rows = predict(args.robot, args.predict, args.out)
        print(f"wrote {args.out}: {rows} predicted tips (mm, the tracker's frame)")
        return 0
    if not args.data:
        raise ConfigError("identify: --data CSV... (or --predict CSV...)")
    report = identify(args.robot, args.data, args.out, holdout=args.holdout, val=args.val,
                      pull_sign=args.pull_sign, seed=args.seed,
                      fit_marker_offset=args.fit_marker_offset,
                      repeat_tolerance_m=args.repeat_tolerance_mm * 1e-3)
    if args.json:
        keep = ("train", "holdout", "floor_mm", "floor_pairs", "by_label", "parameters",
                "undetermined")
        print(json.dumps({k: report[k] for k in keep if k in report}))
        return 0
    for part in ("train", "holdout"):
        if part in report:
            f = report[part]
            print(f"{part}: tip error mean {f['mean_mm']:.2f} mm, rms {f['rms_mm']:.2f} mm "
                  f"({f['rms_percent']:.2f} % of the length), p95 {f['p95_mm']:.2f}, max "
                  f"{f['max_mm']:.2f}")
    floor = report["floor_mm"]
    within = f"displacements within {report['floor_tolerance_mm']:g} mm"
    print("repeatability floor: " + (f"no command repeated ({within})" if floor is None
                                     else f"{floor:.2f} mm rms over {report['floor_pairs']} "
                                          f"pairs of rows ({within})"))
    p = report["parameters"]
    print("angle offsets (deg): " + ", ".join(
        f"{a:+.2f} +- {s:.2f}" for a, s in zip(p["angle_offsets_deg"],
                                                p["angle_offsets_se_deg"], strict=True)))
    print("tendon radii (mm): " + ", ".join(
        f"{r * 1e3:.2f} +- {s * 1e3:.2f}" for r, s in zip(p["tendon_radius_m"],
                                                         p["tendon_radius_se_m"], strict=True)))
    if p["sections"] == "inextensible":
        print("slack (mm, negative: pretension): " + "; ".join(
            ", ".join(f"{z:+.2f}" for z in row) for row in p["zero_offsets_mm"]))
        print("bending stiffness over the first section's: " + ", ".join(
            f"{k:.2f}" for k in p["bending_stiffness_ratio"])
            + f"; tendons' k d^2 / K_1: {p['tendon_stiffness_ratio']:.1f}")
    for combination in report["undetermined"]:
        print("the recording leaves a combination of these free (changed together, they move "
              "no tip; a tendon's slack shows where it goes slack or pulls alone): "
              + ", ".join(combination))
    print(f"wrote {args.out}, {args.out}.report.json and {args.out}.png")
    return 0



