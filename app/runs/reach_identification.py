"""Identifying what the robot can hold (core.reach) from its simulated plant, by a sweep.

For each of a few pulls, one tendon of the base section (or two together) is shortened with
the others paid out to their longest: the section bends towards the pull until the slack
tendons just stop pulling, so the shape it settles in lies on the edge of the reachable set.
The sweep is made on one section alone, and again with a second section held straight on top
(the weight it carries). Each shape is read as the loop would read it, PCC arcs through the
section tips (each tip's pose relative to its section's base), in the model's tendon radius.
On the edge, for the slack tendons j,

    l_j - s = k L0 - k s + c_g G_j,   G_j = core.reach's gravity term for c_g = 1,

a linear least-squares problem in (k L0, k, c_g) (core.reach.fit_reach), with the robot
file's section_mass_kg (a weighed module; without it, or without gravity, c_g is not fitted).

The shapes are a sweep's runs (app.runs.sweep: local processes or Ray, --resume).
`python -m app calibrate reach --config F --out FILE` prints the [robot] keys to store in the
robot file (reach_rest_length_m, reach_bend_coupling, reach_gravity_coupling_m_per_nm) and writes
them to FILE. It needs `[sim] plant = "cosserat"`: the PCC plant has no coupling to identify,
and on hardware the sweep (open loop, to the tendons' slack edge) is not done yet.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from app.config import Config, ConfigError, config_from_dict, to_dict
from core.reach import Reach, fit_reach
from core.rotations import invert_transform
from core.state_estimation import bend_from_tip_point

SETTLE_S = 4.0
PULLS_M = (0.17, 0.15, 0.13, 0.11)
CARRIED_LENGTH_M = 0.15     # the straight section on top, in the second sweep


def edge_specs(cfg: Config, pulls_m, sections: int = 1) -> list:
    """The sweep's runs (app.runs.sweep.RunSpec) for one section alone (sections 1) or carrying
    a second (2): towards a tendon, and between two, at each pull."""
    from app.runs.sweep import RunSpec

    as_json = to_dict(cfg)
    return [RunSpec({"config": as_json, "sections": sections, "pulled": list(pulled),
                     "pull_m": float(pull)},
                    f"{sections}_sections/pull_{'_'.join(map(str, pulled))}_{pull * 1e3:.0f}mm",
                    f"{sections} section(s), tendon(s) {pulled} at {pull * 1e3:.0f} mm")
            for pulled in ((0,), (1, 2)) for pull in pulls_m]


def edge_run(params: dict, _folder: Path) -> dict:
    """One shape on the edge (app.runs.sweep's run_one): the model's tendon lengths (sections x
    3) of the shape the rod settles in, and the slack tendons of section 1."""
    from app.config.robot_model import model_from_config
    from app.devices.sim import make_sim_devices

    cfg = config_from_dict(params["config"])
    sections, pulled = params["sections"], params["pulled"]
    one = dataclasses.replace(cfg, robot=dataclasses.replace(cfg.robot, sections=sections))
    model = model_from_config(one)
    setpoint = np.full((sections, 3), CARRIED_LENGTH_M)
    setpoint[0] = one.robot.length_max_m
    setpoint[0, pulled] = params["pull_m"]
    # The motors start where they are to be; the rod settles from the PCC shape.
    world = make_sim_devices(one, model, lambda: 0.0, start_lengths_m=setpoint).plant
    world.advance_to(SETTLE_S)
    tips = world.true_tip_poses()
    bases = np.concatenate([np.eye(4)[None], tips[:-1]])
    q = np.array([bend_from_tip_point((invert_transform(b) @ t)[:3, 3])
                  for b, t in zip(bases, tips, strict=True)])
    return {"lengths_m": model.lengths_from_bend(q).tolist(),
            "slack": [j for j in range(3) if j not in pulled]}


def identify_reach(cfg: Config, pulls_m=PULLS_M, options=None,
                   out_dir: Path | None = None) -> tuple[Reach, np.ndarray]:
    """(the fitted Reach, rows (s, max slack excess l_j - s, fitted excess) in m). The shapes
    go through the sweep runner (app.runs.sweep; options: its SweepOptions), its folder out_dir
    (None: a temporary one); a shape that failed to settle is a ConfigError with its reason."""
    import contextlib
    import tempfile

    from app.runs.sweep import SweepOptions, run_sweep  # the runs' own runner

    mass = cfg.robot.section_mass_kg if cfg.sim.cosserat.gravity_mps2 > 0 else 0.0
    specs = edge_specs(cfg, pulls_m) + (edge_specs(cfg, pulls_m, 2) if mass else [])
    with (tempfile.TemporaryDirectory() if out_dir is None
          else contextlib.nullcontext(out_dir)) as folder:
        sweep = run_sweep(specs, edge_run, Path(folder), options or SweepOptions(),
                          title="reach")
    if sweep.interrupted:
        raise KeyboardInterrupt
    if sweep.failed:
        raise ConfigError(f"calibrate reach: {sweep.failed[0].spec.label}: "
                          f"{sweep.failed[0].error}")
    shapes = [(np.array(r["lengths_m"]), r["slack"]) for r in sweep.results]
    reach, rows = fit_reach(shapes, cfg.robot.tendon_radius_m, mass)
    # The weighed mass goes to the robot file even when gravity's part was not fitted.
    return dataclasses.replace(reach, section_mass_kg=cfg.robot.section_mass_kg), rows


def identify_reach_command(cfg: Config, out: Path, options=None) -> int:
    """options: the sweep's (app.runs.sweep.SweepOptions); its folder is FILE's stem +
    ".sweep" beside FILE (progress.json, each shape's sweep_run.json for --resume)."""
    if not cfg.devices.simulated or cfg.sim.plant != "cosserat":
        raise ConfigError('sim.plant: reach is identified on the simulated Cosserat plant: set '
                          '[sim] plant = "cosserat" (and the simulated devices)')
    print(f"sweeping {2 * len(PULLS_M)} pulls on one section of the Cosserat plant"
          + (", and again carrying a second" if cfg.robot.section_mass_kg else
             " (robot.section_mass_kg not given: gravity's part is not fitted)") + " ...",
          flush=True)
    reach, points = identify_reach(cfg, options=options,
                                   out_dir=out.parent / f"{out.stem}.sweep")
    print("  length (mm)  slack tendon excess (mm)  fit (mm)")
    for s, excess, fit in points:
        print(f"  {s * 1e3:10.1f}  {excess * 1e3:24.2f}  {fit * 1e3:8.2f}")
    text = (f"[robot]\nreach_rest_length_m = {reach.rest_length_m:.4f}\n"
            f"reach_bend_coupling = {reach.bend_coupling:.3f}\n"
            f"reach_gravity_coupling_m_per_nm = {reach.gravity_coupling_m_per_nm:.3f}\n"
            f"section_mass_kg = {reach.section_mass_kg:g}\n")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("# What the tendons can hold (python -m app calibrate reach): put these keys "
                   "in the robot file's [robot] table.\n" + text)
    print(text + f"wrote {out}")
    return 0
