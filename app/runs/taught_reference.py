"""References a robot holds, taught on the simulated plant: the lab's snapshot protocol.

Where the project has no reach model for a robot (core.reach holds for three tendons a section
routed per section), a sampled shape may be one its tendons cannot hold: on the Cosserat plant
a base-routed extensible robot bends its proximal sections with the distal tendons' pull, and
gravity pulls every section long. A lab then teaches its references: it drives the motors to
some lengths, lets the robot come to rest and takes that shape as the reference. Here the motors
go to a sampled reference's lengths, the plant of the configuration (with its gravity, friction
and radius error) settles, and the reference is the PCC arcs through the markers where the
robot came to rest (core.state_estimation's section-by-section fit of the true marker points,
no camera in between), as tendon lengths of the model's tendon map.
"""

from __future__ import annotations

import numpy as np

from app.config import Config
from app.config.robot_model import model_from_config
from app.devices.sim import make_sim_plant
from core.pcc import section_transform
from core.reference_sampler import ReferenceSpace, is_acceptable, sample_reference
from core.rotations import invert_transform
from core.state_estimation import bend_from_feature_point

SETTLE_S = 3.0      # the Cosserat rod under gravity is within 0.1 mm of rest after 2-3 s
PRETENSION_N = 0.01     # pulling: the backlash leaves a taken-up tendon 0.02-0.5 N
TAKE_UP_M = 0.001
TAKE_UP_ROUNDS = 4


def arcs_through_markers(tip_poses: np.ndarray, marker_offset_m: np.ndarray) -> np.ndarray:
    """(N, 3) bend coordinates of the PCC arcs whose markers (offset (N, 3) in each tip frame)
    are where the markers of the true tip poses (N, 4, 4) are."""
    markers = np.einsum("nij,nj->ni", tip_poses[:, :3, :3], marker_offset_m) + tip_poses[:, :3, 3]
    bends, base = np.empty((len(tip_poses), 3)), np.eye(4)
    for k, point in enumerate(markers):
        local = invert_transform(base)[:3] @ np.append(point, 1.0)
        bends[k], _ = bend_from_feature_point(local, marker_offset_m[k])
        base = base @ section_transform(bends[k])
    return bends


def taught_reference(cfg: Config, motor_lengths_m: np.ndarray, settle_s: float = SETTLE_S,
                     pretension_n: float = PRETENSION_N) -> tuple[np.ndarray, np.ndarray] | None:
    """(reference tendon lengths (N, T), bends (N, 3)): the shape the configuration's plant
    comes to rest in with its motors at motor_lengths_m (N, T), its slack tendons taken up until
    three in every section pull at least pretension_n; None if that takes more than
    TAKE_UP_ROUNDS rounds.

    Why take up the slack: held by fewer tendons than its degrees of freedom, a section rests on
    the edge of what it can hold, and the camera's and the model's errors put the servo's goal
    past it. (Measured on the realistic tapered profile without a camera calibration: 5 of 20
    references taught without the take-up converged, 1 of 10 with it; with the calibration, 19
    of 20 with it. Its own share of that was not measured apart.)"""
    model = model_from_config(cfg)
    motors = np.array(motor_lengths_m, float)
    plant = make_sim_plant(cfg, model, start_lengths_m=motors)
    plant.advance_to(settle_s)
    tensions = getattr(plant, "tensions_n", None)      # a PCC plant's tendons never go slack
    shortest = model.stops_m()[0]
    for round_ in range(TAKE_UP_ROUNDS + 1):
        if tensions is None:
            break
        slack = tensions() < pretension_n
        # Three pulling tendons hold a section's three degrees of freedom; a fourth one is
        # redundant, and with the motors' deadband and backlash two opposite ones are seldom
        # both taut (one taken up slackens the other).
        loose = slack.sum(axis=1) > slack.shape[1] - 3
        if not loose.any():
            break
        if round_ == TAKE_UP_ROUNDS:
            return None
        slack &= loose[:, None]
        # Shorter than its path by TAKE_UP_M: the tendon pulls, and the robot moves off the edge.
        motors[slack] = np.maximum(plant.tendon_path_m()[slack] - TAKE_UP_M, shortest[slack])
        with plant.lock:
            plant.set_setpoint(motors)
        plant.advance_to(plant.time_s + settle_s)
    bends = arcs_through_markers(plant.true_tip_poses(), model.marker_offset_m)
    return model.lengths_from_bend(bends), bends


def sample_taught_reference(rng: np.random.Generator, cfg: Config, max_tries: int = 10
                            ) -> tuple[np.ndarray, np.ndarray]:
    """A taught reference from motor lengths drawn by core.reference_sampler, drawn again until
    the robot holds it with every tendon pulling and the shape it rests in is itself an
    acceptable reference (every part inside its section's range, every marker in view)."""
    space = ReferenceSpace(model_from_config(cfg))
    for _ in range(max_tries):
        motors, _ = sample_reference(rng, space)
        taught = taught_reference(cfg, motors)
        if taught is not None and is_acceptable(*taught, space):
            return taught
    raise RuntimeError(f"no taught reference in {max_tries} tries was an acceptable one")
