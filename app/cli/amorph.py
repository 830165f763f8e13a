"""`python -m app amorph ...`: one reference shape for a goal, printed as JSON (--json) or text.

Exit status 0 when it answered (reachable or not), 2 for invalid input (then the JSON still
carries the reason)."""

from __future__ import annotations

import dataclasses
import json
import math
import sys

from app.config import ConfigError, ReferenceConfig, load_config
from app.config.reference_shape import goal_and_options
from app.config.robot_model import model_from_config
from core.amorph import InvalidGoal, resolve_goal, solve


def run(args) -> int:
    cfg = load_config(args.scenario)
    model = model_from_config(cfg)
    if args.goal_pixel is not None and args.goal_depth_m is None and not args.plane:
        raise ConfigError("--goal-pixel needs --goal-depth-m or --plane")
    if args.goal_pixel is None and (args.goal_depth_m is not None or args.plane):
        raise ConfigError("--goal-depth-m and --plane go with --goal-pixel")
    ref = ReferenceConfig(
        goal_point_m=args.goal_point_m, goal_pixel=args.goal_pixel,
        goal_depth_m=args.goal_depth_m, plane=args.plane, balance=args.balance,
        tangent=args.tangent, tangent_weight=args.tangent_weight, obstacles=args.obstacles,
        clearance_m=args.clearance_m, max_bend_deg=args.max_bend_deg)
    goal, opts = goal_and_options(ref, model)
    budget = getattr(args, "time_budget_ms", None)
    if budget is not None:
        if not (math.isfinite(budget) and budget > 0):
            raise ConfigError("--time-budget-ms: must be a positive number of milliseconds")
        opts = dataclasses.replace(opts, time_budget_ms=budget)
    sol = solve(goal, model, opts)
    invalid = False
    try:
        resolve_goal(goal, model)
    except InvalidGoal:
        invalid = True
    if args.json:
        print(json.dumps(sol.to_json()))
    else:
        print(f"reachable: {sol.reachable}" + (f" ({sol.reason})" if sol.reason else ""))
        for k, a in enumerate(sol.arcs):
            print(f"  section {k + 1}: length {a['length_m'] * 1e3:.1f} mm, curvature "
                  f"{a['curvature_per_m']:.2f} 1/m, direction {a['direction_deg']:.1f} deg")
        if sol.bend is not None:
            print(f"residual {sol.residual_mm:.3f} mm / {sol.residual_px:.3f} px, "
                  f"solved in {sol.solve_ms:.1f} ms")
        for w in sol.warnings:
            print(f"warning: {w}", file=sys.stderr)
    return 2 if invalid else 0
