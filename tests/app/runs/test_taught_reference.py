"""Taught references: the shape the plant rests in, as PCC arcs through its markers."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.config import load_config
from app.config.robot_model import model_from_config
from app.runs.taught_reference import arcs_through_markers, taught_reference
from core.pcc import bend_from_arc, chain_transforms
from core.reference_sampler import ReferenceSpace, sample_reference

from .conftest import ROOT

TAPERED = ROOT / "static" / "scenarios" / "tapered_three_sections.toml"
REALISTIC_TAPERED = ROOT / "static" / "scenarios" / "realistic_tapered_three_sections.toml"
ARC = st.tuples(st.floats(0.06, 0.2), st.floats(0.0, 12.0), st.floats(-np.pi, np.pi))


@settings(max_examples=40, deadline=None)
@given(st.lists(ARC, min_size=1, max_size=4), st.floats(-0.04, 0.04), st.floats(0.0, 0.04))
def test_the_arcs_through_the_markers_of_a_pcc_shape_are_that_shape(arcs, off_x, off_y):
    bends = np.array([bend_from_arc(*a) for a in arcs])
    offsets = np.tile([off_x, off_y, 0.0], (len(arcs), 1))
    np.testing.assert_allclose(arcs_through_markers(chain_transforms(bends), offsets), bends,
                               atol=1e-7)


def test_on_a_pcc_plant_true_to_the_model_the_taught_shape_is_the_commanded_one():
    cfg = load_config(TAPERED, need_reference=True)
    cfg = dataclasses.replace(cfg, sim=dataclasses.replace(
        cfg.sim, tendon_radius_error=0.0, motor_deadband_m=0.0, tendon_backlash_m=0.0))
    model = model_from_config(cfg)
    motors, bends = sample_reference(np.random.default_rng(3), ReferenceSpace(model))
    lengths, taught = taught_reference(cfg, motors)
    np.testing.assert_allclose(taught, bends, atol=1e-7)
    np.testing.assert_allclose(lengths, motors, atol=1e-7)


@pytest.mark.sim_clock
def test_under_gravity_the_tapered_robot_rests_longer_and_less_bent_than_its_motors_say():
    """On the realistic Cosserat profile the robot's weight pulls it long and straightens it;
    the taught reference is where it is, not where the motors' lengths would put a PCC arc."""
    pytest.importorskip("elastica")
    cfg = load_config(REALISTIC_TAPERED, need_reference=True)
    model = model_from_config(cfg)
    rng, taught = np.random.default_rng(5), None
    while taught is None:       # some drawn shapes it cannot be made to hold with three
        motors, bends = sample_reference(rng, ReferenceSpace(model))    # tendons a section
        taught = taught_reference(cfg, motors)
    taught = taught[1]
    tips = chain_transforms(taught)[:, :3, 3]
    commanded = chain_transforms(bends)[:, :3, 3]
    assert tips[-1, 2] > commanded[-1, 2]                       # lower (gravity is +z)
    assert np.linalg.norm(tips[-1] - commanded[-1]) > 2e-3      # and not where PCC says
