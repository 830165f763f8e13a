"""The PCC plant's sections of fixed length (drivers.sim.pcc_plant with core.tendon_statics):
what a reader can check by hand on a one-section robot and on the NiTi robot's file."""

import numpy as np
import pytest

from core.tendon_routing import TendonRouting
from drivers.sim.pcc_plant import PccPlant, SimRobotParams

pytestmark = pytest.mark.sim_clock

D, L = 0.005, 0.1


def plant(slack=0.0, error=0.0) -> PccPlant:
    routing = TendonRouting.uniform(1, D, fixed_lengths_m=(L,), pretension_m=0.001)
    params = SimRobotParams(sections=1, model_tendon_radius_m=D, tendons=routing,
                            tendon_radius_error=error, length_min_m=L - 0.01,
                            length_max_m=L + 0.01, section_length_max_m=(L,),
                            backbone_bending_stiffness_nm2=0.005, tendon_stiffness_n_per_m=1e4,
                            tendon_slack_m=slack)
    return PccPlant(params)


def test_at_rest_the_robot_is_straight_at_its_length_and_a_common_pull_bends_nothing():
    p = plant()
    np.testing.assert_allclose(p.lengths_m, L - 0.001)           # taut: the pretension pull
    np.testing.assert_allclose(p.true_bend(), [[L, 0.0, 0.0]], atol=1e-15)
    p.reset(p.lengths_m - 0.002)                                 # all three 2 mm more
    np.testing.assert_allclose(p.true_bend(), [[L, 0.0, 0.0]], atol=1e-15)


def test_one_tendon_pulled_bends_toward_it_and_less_than_the_model_says():
    """The model's map puts theta = pull / d (its own and the pretension's share); the plant's
    tendons stretch under the backbone's moment, so it bends by less, K / (k d^2) less."""
    p = plant()
    model = p.params.model_tendons
    lengths = p.lengths_m.copy()
    lengths[0, 0] -= 0.003                                       # the tendon at 90 deg
    p.reset(lengths)
    q = p.true_bend()[0]
    want = model.bend_from_lengths(lengths)[0]
    assert q[0] == L and q[1] == pytest.approx(0.0, abs=1e-12)
    assert 0.5 * want[2] < q[2] < want[2]                        # toward +y, short of the map


def test_a_slack_tendon_pulls_nothing_until_its_slack_is_taken_up():
    """4 mm of slack on the tendon at 90 deg: at rest the other two, pretensioned, bend the
    section away from it (toward -y), which lengthens its path by d |w| (1.4 mm); 1 mm more of
    its pull changes nothing (still slack); 6 mm takes the slack up and bends it toward the
    tendon."""
    p = plant(slack=((0.004, 0.0, 0.0),))
    rest = p.true_bend()[0]
    assert rest[0] == L and rest[2] < -0.01
    lengths = p.lengths_m.copy()
    assert 0.003 - 0.001 > D * abs(rest[2]) > 0.001            # its path, away from the bend
    lengths[0, 0] -= 0.001
    p.reset(lengths)
    np.testing.assert_allclose(p.true_bend()[0], rest, atol=1e-12)
    lengths[0, 0] -= 0.005
    p.reset(lengths)
    assert p.true_bend()[0, 2] > 0.05
