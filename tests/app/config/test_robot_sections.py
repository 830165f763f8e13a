"""[[robot.section]], tendons and routing: a tapered robot's own geometry reaches the model, the
scalar keys still mean "every section", and every wrong value is refused by its key."""

from pathlib import Path

import numpy as np
import pytest

from app.config import ConfigError, load_config, loads_config
from app.config.robot_model import model_from_config

pytestmark = pytest.mark.sim_clock

ROOT = Path(__file__).resolve().parents[3]
TAPERED = ROOT / "static" / "scenarios" / "tapered_three_sections.toml"
REF2 = """
[reference]
arcs = [{length_m = 0.15, curvature_per_m = 5.0, direction_deg = 30.0},
        {length_m = 0.12, curvature_per_m = 2.0, direction_deg = 0.0}]
"""


def test_the_tapered_robot_reaches_the_model_section_by_section():
    model = model_from_config(load_config(TAPERED, need_reference=True))
    np.testing.assert_array_equal(model.tendon_radius_m, [0.014, 0.011, 0.008])
    np.testing.assert_array_equal(model.body_radius_m, [0.022, 0.018, 0.014])
    np.testing.assert_array_equal(model.marker_offset_m[:, 1], [0.032, 0.028, 0.024])
    assert model.lengths_shape == (3, 4) and model.routing == "from_base"
    assert model.tendons.null_space().shape == (12, 3)        # one pretension a section
    low, high = model.stops_m()
    # Routed from the base, a motor's stops are the sums of the ranges along its path.
    np.testing.assert_allclose(low[:, 0], [0.09, 0.17, 0.24])
    np.testing.assert_allclose(high[:, 0], [0.16, 0.30, 0.42])
    np.testing.assert_allclose(model.retracted_lengths(), low)


def test_the_scalar_keys_mean_every_section_and_give_the_papers_model():
    plain = model_from_config(loads_config(REF2, need_reference=True))
    spelled = model_from_config(loads_config(
        "[robot]\ntendons = 3\nrouting = 'per_section'\n"
        + "[[robot.section]]\n[[robot.section]]\ntendon_angles_deg = [90, 210, 330]\n" + REF2,
        need_reference=True))
    assert plain.tendons == spelled.tendons
    np.testing.assert_allclose(plain.tendons.matrix(), np.kron(np.eye(2), np.array(
        [[1.0, -0.02 * np.cos(a), -0.02 * np.sin(a)] for a in np.deg2rad([90, 210, 330])])))
    np.testing.assert_array_equal(plain.stops_m()[0], np.full((2, 3), 0.08))


def test_a_section_gives_only_what_differs():
    cfg = loads_config("[[robot.section]]\ntendon_radius_m = 0.03\n[[robot.section]]\n" + REF2,
                       need_reference=True)
    np.testing.assert_array_equal(model_from_config(cfg).tendon_radius_m, [0.03, 0.02])


FOUR = "[robot]\ntendons = 4\n"


@pytest.mark.parametrize("text, key, words", [
    ("[[robot.section]]\n" + REF2, "robot.section", "one [[robot.section]] table a section"),
    ("[[robot.section]]\nradius = 0.02\n[[robot.section]]\n" + REF2, "robot.section[0].radius",
     "unknown key"),
    ("[[robot.section]]\ntendons = 4\n[[robot.section]]\n" + REF2, "robot.section[0].tendons",
     "as many tendons"),
    ("[robot]\ntendons = 5\n" + REF2, "robot.tendons", "3 or 4"),
    (FOUR + "tendon_angles_deg = [90, 180, 270]\n" + REF2, "robot.tendon_angles_deg",
     "one angle a tendon"),
    (FOUR + "tendon_angles_deg = [0, 10, 20, 30]\n" + REF2, "robot.tendon_angles_deg",
     "surround the axis"),
    ("[robot]\nrouting = 'through'\n" + REF2, "robot.routing", "per_section, from_base"),
    ("[[robot.section]]\nlength_min_m = 0.3\n[[robot.section]]\n" + REF2,
     "robot.section[0].length_min_m", "below the length_max_m"),
    (FOUR + "[devices.actuator]\ntype = 'dynamixel'\nport = 'twin'\n" + REF2,
     "devices.actuator.ids", "needs 2 lists of 4 servo ids"),
    (FOUR + "reach_rest_length_m = 0.25\nreach_bend_coupling = 0.5\n" + REF2,
     "robot.reach_bend_coupling", "three tendons a section"),
    # A four-tendon robot's reference lengths have four a section.
    (FOUR + "[reference]\ntendon_lengths_m = [[0.1, 0.1, 0.1], [0.1, 0.1, 0.1]]\n",
     "reference.tendon_lengths_m", "[l1, l2, l3, l4]"),
])
def test_a_wrong_geometry_is_refused_by_its_key(text, key, words):
    with pytest.raises(ConfigError) as err:
        loads_config(text, need_reference=True)
    assert str(err.value).startswith(key + ":") and words in str(err.value), str(err.value)


def test_routed_from_the_base_a_reference_outside_a_sections_range_is_refused():
    """Each motor is within its stops (the sums), but section 3's part is too long."""
    text = TAPERED.read_text().split("[reference]")[0] + (
        "[reference]\ntendon_lengths_m = [[0.155, 0.155, 0.155, 0.155], "
        "[0.29, 0.29, 0.29, 0.29], [0.415, 0.415, 0.415, 0.415]]\n")
    with pytest.raises(ConfigError, match=r"reference.tendon_lengths_m: section 3: its tendons "
                                          r"would be 125.0-125.0 mm long in it, outside its "
                                          r"length range \[70.0, 120.0\] mm"):
        loads_config(text, need_reference=True)
