"""Identifying what the robot can hold (core.reach) from its simulated plant, by a sweep.

For each of a few pulls, one tendon of a section (or two together) is shortened with the others
paid out to their longest: the section bends towards the pull until the slack tendons just
stop pulling, so the shape it settles in lies on the edge of the reachable set. Each shape is
read as the loop would read it, a PCC arc through the section's tip (its pose relative to the
section's base), in the model's tendon radius; the line max_j(l_j) - s = k (L0 - s) through
these edge shapes gives k and L0. Runs on a one-section plant under its own weight.

`python -m app calibrate reach --config F --out FILE` prints the two [robot] keys to store in
the robot file (reach_rest_length_m, reach_bend_coupling) and writes them to FILE. It needs
`[sim] plant = "cosserat"`: the PCC plant has no coupling to identify, and on hardware the
sweep (open loop, to the tendons' slack edge) is not done yet.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from app.config import Config, ConfigError
from core.reach import Reach
from core.state_estimation import bend_from_tip_point
from core.tendons import lengths_from_bend

SETTLE_S = 4.0


def edge_shapes(cfg: Config, pulls_m) -> list[np.ndarray]:
    """Model tendon lengths (3,) of the edge shapes of one section of the configured plant."""
    from app.model import model_from_config
    from app.sim_devices import make_sim_devices

    one = dataclasses.replace(cfg, robot=dataclasses.replace(cfg.robot, sections=1))
    model = model_from_config(one)
    r = one.robot
    shapes = []
    for pulled in ((0,), (1, 2)):                   # towards a tendon, between two
        for pull in pulls_m:
            setpoint = np.full((1, 3), r.length_max_m)
            setpoint[0, list(pulled)] = pull
            # The motors start where they are to be; the rod settles from the PCC shape.
            world = make_sim_devices(one, model, lambda: 0.0, start_lengths_m=setpoint).world
            world.advance_to(SETTLE_S)
            tip = world.true_tip_poses()[0]
            q = bend_from_tip_point(tip[:3, 3])
            shapes.append(lengths_from_bend(q, model.tendon_radius_m))
    return shapes


PULLS_M = (0.17, 0.15, 0.13, 0.11)


def identify_reach(cfg: Config, pulls_m=PULLS_M) -> tuple[Reach, np.ndarray]:
    """(the fitted Reach, the edge shapes' (s, max_j l_j - s) in m, (M, 2))."""
    shapes = np.array(edge_shapes(cfg, pulls_m))
    s = shapes.mean(axis=1)
    excess = np.max(shapes - s[:, None], axis=1)
    slope, intercept = np.polyfit(s, excess, 1)     # excess = k L0 - k s
    k = -slope
    return Reach(float(intercept / k), float(k)), np.stack([s, excess], axis=1)


def identify_reach_command(cfg: Config, out: Path) -> int:
    if not cfg.devices.simulated or cfg.sim.plant != "cosserat":
        raise ConfigError('sim.plant: reach is identified on the simulated Cosserat plant: set '
                          '[sim] plant = "cosserat" (and the simulated devices)')
    print(f"sweeping {2 * len(PULLS_M)} pulls on one section of the Cosserat plant ...",
          flush=True)
    reach, points = identify_reach(cfg)
    line = np.polyval([-reach.bend_coupling, reach.bend_coupling * reach.rest_length_m],
                      points[:, 0])
    print("  length (mm)  tendon excess (mm)  fit (mm)")
    for (s, excess), fit in zip(points, line, strict=True):
        print(f"  {s * 1e3:10.1f}  {excess * 1e3:18.2f}  {fit * 1e3:8.2f}")
    text = (f"[robot]\nreach_rest_length_m = {reach.rest_length_m:.4f}\n"
            f"reach_bend_coupling = {reach.bend_coupling:.3f}\n")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("# What the tendons can hold (python -m app calibrate reach): put these keys "
                   "in the robot file's [robot] table.\n" + text)
    print(text + f"wrote {out}")
    return 0
