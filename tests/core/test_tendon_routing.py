"""core.tendon_routing against an independent computation: each tendon's path as the chain of
PCC frames along the backbone (core.pcc.frames_along_backbone) carries its eyelets, and the
tendon is the polyline through them, section by section, from its anchor (its own section's
base, or the robot's base) to its section's tip. Random shapes of a tapered three-section robot
with four tendons a section, routed from the base, and of the paper's robot."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.pcc import bend_from_arc, frames_along_backbone
from core.tendon_routing import TendonRouting, evenly_spaced_angles_rad
from core.tendons import lengths_from_bend
from tests.conftest import arcs_strategy

pytestmark = pytest.mark.sim_clock

TAPERED = TendonRouting(radii_m=(0.014, 0.011, 0.008),
                        angles_rad=tuple(evenly_spaced_angles_rad(4) + np.deg2rad(15.0 * k)
                                         for k in range(3)),
                        routing="from_base")


def path_lengths(routing: TendonRouting, q, samples: int = 400) -> np.ndarray:
    """Every tendon's length as the polyline through its eyelets (independent of the matrix)."""
    frames = frames_along_backbone(q, samples)
    out = []
    for i, angles in enumerate(routing.angles_rad):
        first = 0 if routing.routing == "from_base" else i
        for psi in angles:
            total = 0.0
            for k in range(first, i + 1):
                d = routing.radii_m[k]
                eyelet = np.array([d * np.cos(psi), d * np.sin(psi), 0.0, 1.0])
                block = frames[k * samples:(k + 1) * samples + 1]     # section k, both ends
                points = (block @ eyelet)[:, :3]
                total += np.linalg.norm(np.diff(points, axis=0), axis=1).sum()
            out.append(total)
    return np.array(out)


def shapes(sections: int):
    """Bend coordinates (N, 3) of random arcs (tests.conftest's, straight ones among them),
    bent up to 1.5 rad: the polylines of 400 points keep within 1e-7 m of the arcs."""
    return arcs_strategy(sections, max_theta=1.5).map(
        lambda a: bend_from_arc(a[:, 0], a[:, 1], a[:, 2]))


@settings(max_examples=40, deadline=None)
@given(shapes(3))
def test_the_lengths_of_a_tapered_four_tendon_robot_routed_from_the_base_are_its_paths(q):
    np.testing.assert_allclose(TAPERED.lengths(q), path_lengths(TAPERED, q), atol=1e-6)


@settings(max_examples=40, deadline=None)
@given(shapes(3))
def test_per_section_routing_is_each_sections_own_path(q):
    own = TendonRouting(TAPERED.radii_m, TAPERED.angles_rad, "per_section")
    np.testing.assert_allclose(own.lengths(q), path_lengths(own, q), atol=1e-6)


@settings(max_examples=25, deadline=None)
@given(shapes(2))
def test_three_tendons_a_section_at_one_radius_is_the_papers_tendon_map(q):
    paper = TendonRouting.uniform(2, 0.02)
    np.testing.assert_allclose(paper.lengths(q), lengths_from_bend(q, 0.02).ravel(),
                               atol=1e-15)
    assert paper.null_space().shape == (6, 0)


@settings(max_examples=10, deadline=None)
@given(shapes(3))
def test_the_matrix_is_the_jacobian_of_the_paths(q):
    """Central differences of the polyline lengths in every bend coordinate."""
    h = 1e-6
    numeric = np.empty((sum(TAPERED.tendons), 9))
    for c in range(9):
        dq = np.zeros(9)
        dq[c] = h
        numeric[:, c] = (path_lengths(TAPERED, q + dq.reshape(3, 3), 100)
                         - path_lengths(TAPERED, q - dq.reshape(3, 3), 100)) / (2 * h)
    np.testing.assert_allclose(TAPERED.matrix(), numeric, atol=2e-5)


def test_routed_from_the_base_the_map_is_block_lower_triangular():
    r = TAPERED.matrix()
    assert r.shape == (12, 9)
    for i in range(3):
        for k in range(3):
            block = r[4 * i:4 * i + 4, 3 * k:3 * k + 3]
            assert np.any(block) == (k <= i), (i, k)
    own = TendonRouting(TAPERED.radii_m, TAPERED.angles_rad, "per_section").matrix()
    assert all(not np.any(own[4 * i:4 * i + 4, 3 * k:3 * k + 3])
               for i in range(3) for k in range(3) if k != i)


@settings(max_examples=25, deadline=None)
@given(shapes(3), st.lists(st.floats(-0.01, 0.01), min_size=3, max_size=3))
def test_four_tendons_a_section_leave_a_pretension_that_changes_no_shape(q, tension):
    """One null-space direction a section (a fourth tendon); lengths moved along it give the
    same shape back, and lengths of a shape give it back exactly."""
    null = TAPERED.null_space()
    assert null.shape == (12, 3)
    np.testing.assert_allclose(TAPERED.matrix().T @ null, 0.0, atol=1e-12)
    lengths = TAPERED.lengths(q)
    np.testing.assert_allclose(TAPERED.bend_from_lengths(lengths), q, atol=1e-12)
    np.testing.assert_allclose(TAPERED.bend_from_lengths(lengths + null @ tension), q,
                               atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(shapes(2))
def test_the_shape_jacobian_of_the_papers_robot_is_the_one_the_loop_uses(q):
    from core.shape_jacobian import shape_jacobian

    paper = TendonRouting.uniform(2, 0.02)
    lengths = lengths_from_bend(q, 0.02)
    np.testing.assert_allclose(paper.shape_jacobian(lengths.ravel(), (0.0, 0.035, 0.0)),
                               shape_jacobian(lengths, 0.02, (0.0, 0.035, 0.0)), atol=1e-9)


@settings(max_examples=15, deadline=None)
@given(shapes(3), st.lists(st.floats(-1.0, 1.0), min_size=12, max_size=12))
def test_the_routed_shape_jacobian_is_the_feature_points_finite_differences(q, direction):
    """Any tendon motion, a pretension's part included: central differences of the feature
    points of the shape the lengths hold (least squares, core.tendon_routing)."""
    from core.pcc import feature_points

    offset = (0.0, 0.03, 0.0)
    v = np.array(direction)
    lengths = TAPERED.lengths(q)
    h = 1e-7

    def points(tendon_lengths):
        return feature_points(TAPERED.bend_from_lengths(tendon_lengths), offset).ravel()

    numeric = (points(lengths + h * v) - points(lengths - h * v)) / (2 * h)
    np.testing.assert_allclose(TAPERED.shape_jacobian(lengths, offset) @ v, numeric,
                               atol=1e-6 * max(1.0, np.abs(numeric).max()))
    # A pretension moves no feature point.
    np.testing.assert_allclose(TAPERED.shape_jacobian(lengths, offset) @ TAPERED.null_space(),
                               0.0, atol=1e-9)


def test_lengths_come_back_as_shapes_one_row_a_section_a_one_section_robot_too():
    """(N, T) lengths give (N, 3) bends, a batch (P, N, T) gives (P, N, 3), a flat (sum T) gives
    (N, 3): for one section (1, T) is a section's row, not a batch of one flat vector."""
    one, two = TendonRouting.uniform(1, 0.02), TendonRouting.uniform(2, 0.02, tendons=4)
    q1 = np.array([[0.12, 0.5, -0.3]])
    assert one.bend_from_lengths(one.lengths(q1)[None]).shape == (1, 3)
    np.testing.assert_allclose(one.bend_from_lengths(one.lengths(q1).reshape(1, 3)), q1)
    q2 = np.array([[0.12, 0.5, -0.3], [0.1, -0.2, 0.4]])
    l2 = two.lengths(q2)
    np.testing.assert_allclose(two.bend_from_lengths(l2), q2)
    np.testing.assert_allclose(two.bend_from_lengths(l2.reshape(2, 4)), q2)
    assert two.bend_from_lengths(np.stack([l2.reshape(2, 4)] * 5)).shape == (5, 2, 3)


NITI = TendonRouting(radii_m=(0.0045,) * 3,
                     angles_rad=tuple(evenly_spaced_angles_rad(3) + np.deg2rad(30.0 * k)
                                      for k in range(3)),
                     routing="from_base", fixed_lengths_m=(0.06, 0.0625, 0.064),
                     pretension_m=0.001)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-1.2, 1.2), min_size=6, max_size=6),
       st.lists(st.floats(-0.005, 0.005), min_size=9, max_size=9))
def test_sections_of_fixed_length_keep_it_and_their_pretension_bends_nothing(w, pull):
    """A bend's lengths are its paths (the independent polylines) less the shared pretension
    pull, and give the bend back at the sections' lengths; a motion in the null space (a
    section's tendons pulled together) bends nothing, and every other one is seen."""
    q = np.column_stack([NITI.fixed_lengths_m, np.reshape(w, (3, 2))])
    lengths = NITI.lengths(q)
    np.testing.assert_allclose(lengths, path_lengths(NITI, q) - 0.001, atol=2e-6)
    np.testing.assert_allclose(NITI.bend_from_lengths(lengths), q, atol=1e-12)
    # A section's own lengths are its, whatever q says of them.
    stretched = q.copy()
    stretched[:, 0] += 0.01
    np.testing.assert_allclose(NITI.lengths(stretched), lengths, atol=1e-15)
    null = NITI.null_space()
    assert null.shape == (9, 3)
    np.testing.assert_allclose(NITI.bend_from_lengths(lengths + null @ (null.T @ pull)), q,
                               atol=1e-12)
    np.testing.assert_allclose(null.T @ lengths, NITI.rest_null_m(), atol=1e-12)
    bending = np.asarray(pull) - null @ (null.T @ pull)
    moved = NITI.bend_from_lengths(lengths + bending)
    np.testing.assert_allclose(moved[:, 0], NITI.fixed_lengths_m)
    np.testing.assert_allclose(NITI.lengths(moved), lengths + bending, atol=1e-12)


@settings(max_examples=15, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6),
       st.lists(st.floats(-1.0, 1.0), min_size=9, max_size=9))
def test_the_shape_jacobian_of_fixed_lengths_is_the_feature_points_finite_differences(w, v):
    from core.pcc import feature_points

    offset = (0.0, 0.0125, 0.0)
    q = np.column_stack([NITI.fixed_lengths_m, np.reshape(w, (3, 2))])
    lengths, v, h = NITI.lengths(q), np.array(v), 1e-7

    def points(tendon_lengths):
        return feature_points(NITI.bend_from_lengths(tendon_lengths), offset).ravel()

    numeric = (points(lengths + h * v) - points(lengths - h * v)) / (2 * h)
    jac = NITI.shape_jacobian(lengths, offset)
    np.testing.assert_allclose(jac @ v, numeric, atol=1e-6 * max(1.0, np.abs(numeric).max()))
    np.testing.assert_allclose(jac @ NITI.null_space(), 0.0, atol=1e-9)
    with pytest.raises(ValueError, match="for sections of fixed length only"):
        TendonRouting.uniform(2, 0.01, pretension_m=0.001)


def test_the_response_of_stretching_tendons_is_the_statics_finite_differences():
    """With stiffness ratios (a section's bending stiffness over the first's, the tendons'
    k d_1^2 / K_1), the shape Jacobian's tendon-to-bend part is the slack-aware statics'
    (core.tendon_statics, every tendon taut) by central differences; a common pull of a
    section's tendons still bends nothing, and stiff tendons give back the stiff map."""
    from core.tendon_statics import bend_of_lengths, bending_columns

    ratios = ((1.0, 0.8, 1.3), 6.0)
    soft = TendonRouting(NITI.radii_m, NITI.angles_rad, NITI.routing, NITI.fixed_lengths_m,
                         0.003, ratios)
    paths = NITI.paths()
    k1 = 0.04
    bending = np.array(ratios[0]) * k1
    tendon = ratios[1] * k1 / NITI.radii_m[0] ** 2
    q0 = np.column_stack([NITI.fixed_lengths_m, [[0.2, -0.1], [0.1, 0.2], [-0.2, 0.1]]])
    lengths = soft.lengths(q0)            # 3 mm of pretension: every tendon taut

    def bend(tendon_lengths):
        q, tension = bend_of_lengths(paths, np.array(NITI.fixed_lengths_m), tendon_lengths,
                                     bending, tendon)
        assert np.all(tension > 0)
        return q[:, 1:].ravel()

    h = 1e-7
    numeric = np.column_stack([(bend(lengths + h * e) - bend(lengths - h * e)) / (2 * h)
                               for e in np.eye(9)])
    columns = bending_columns(paths)[0].shape[1]
    assert columns == 6
    np.testing.assert_allclose(soft.response[NITI.bend_columns()], numeric, atol=1e-5)
    np.testing.assert_allclose(soft.response @ soft.null_space(), 0.0, atol=1e-9)
    stiff = TendonRouting(NITI.radii_m, NITI.angles_rad, NITI.routing, NITI.fixed_lengths_m,
                          0.003, (ratios[0], 1e9))
    np.testing.assert_allclose(stiff.response, stiff.pinv, atol=1e-4)
