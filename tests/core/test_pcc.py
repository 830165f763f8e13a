"""PCC chain against two independent models: the paper's PUP D-H chain and DESIGN.md's
closed form."""

from decimal import Decimal, localcontext

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from core.pcc import (
    arc_from_bend,
    backbone_points,
    bend_from_arc,
    chain_transforms,
    f0,
    f1,
    f2,
    feature_points,
    frames_along_backbone,
    g0,
    g1,
    section_transform,
)
from core.pup import pup_chain_transforms, pup_section_transform
from tests.conftest import arcs_strategy

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock


def design_md_tip(s, kappa, phi):
    """The tip formula of DESIGN.md, with 1 - cos(th) written as 2 sin^2(th / 2) so that the
    reference itself keeps its digits at tiny bending angles."""
    if kappa == 0:
        return np.array([0.0, 0.0, s])
    th = kappa * s
    one_minus_cos = 2 * np.sin(th / 2) ** 2
    return np.array([np.cos(phi) * one_minus_cos / kappa, np.sin(phi) * one_minus_cos / kappa,
                     np.sin(th) / kappa])


def rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


@given(arcs_strategy(1, max_theta=3.0))
def test_section_matches_design_formula(arcs):
    s, kappa, phi = arcs[0]
    t = section_transform(bend_from_arc(s, kappa, phi))
    np.testing.assert_allclose(t[:3, 3], design_md_tip(s, kappa, phi), atol=1e-12)
    np.testing.assert_allclose(t[:3, :3], rz(phi) @ ry(kappa * s) @ rz(-phi), atol=1e-12)


@given(st.integers(1, 4).flatmap(lambda n: arcs_strategy(n, max_theta=3.0)))
def test_chain_equals_pup_dh_model(arcs):
    np.testing.assert_allclose(chain_transforms(bend_from_arc(*arcs.T)), pup_chain_transforms(arcs),
                               atol=1e-9)


def test_pup_straight_and_known_quarter_circle():
    np.testing.assert_allclose(pup_section_transform(0.1, 0.0, 0.3)[:3, 3], [0, 0, 0.1], atol=1e-15)
    # A quarter circle of radius 0.1 bending along +x ends at (0.1, 0, 0.1), pointing along +x.
    t = pup_section_transform(np.pi / 2 * 0.1, 10.0, 0.0)
    np.testing.assert_allclose(t[:3, 3], [0.1, 0, 0.1], atol=1e-12)
    np.testing.assert_allclose(t[:3, 2], [1, 0, 0], atol=1e-12)


def _decimal_sin_cos(x: Decimal) -> tuple[Decimal, Decimal]:
    """sin and cos by their defining power series in 50-digit decimal arithmetic."""
    s, c, term, n = Decimal(0), Decimal(0), Decimal(1), 0
    while True:
        if abs(term) < Decimal(10) ** -48:
            return s, c
        if n % 2 == 0:
            c += term if n % 4 == 0 else -term
        else:
            s += term if n % 4 == 1 else -term
        n += 1
        term = term * x / n


def exact_coefficients(theta: float) -> dict:
    with localcontext() as ctx:
        ctx.prec = 50
        t = Decimal(theta)
        sn, cs = _decimal_sin_cos(t)
        return {f0: sn / t, f1: (1 - cs) / t**2, f2: (t - sn) / t**3,
                g0: (t * cs - sn) / t**3, g1: (t * sn - 2 * (1 - cs)) / t**4}


@given(st.floats(1e-6, 0.3))
def test_series_and_closed_forms_agree_with_high_precision(theta):
    # Just above the switch (0.1 rad) the closed form of g1 keeps ~2e-11 relative; the series
    # below it and every other coefficient are good to ~1e-15.
    for fn, exact in exact_coefficients(theta).items():
        assert abs(float(fn(np.float64(theta))) - float(exact)) < 1e-10 * abs(float(exact))


@given(arcs_strategy(3))
def test_arc_bend_round_trip(arcs):
    s, kappa, phi = arc_from_bend(bend_from_arc(*arcs.T))
    np.testing.assert_allclose(s, arcs[:, 0])
    np.testing.assert_allclose(kappa * s, arcs[:, 1] * arcs[:, 0], atol=1e-12)
    bent = arcs[:, 1] * arcs[:, 0] > 1e-9
    np.testing.assert_allclose(np.exp(1j * phi[bent]), np.exp(1j * arcs[bent, 2]), atol=1e-6)


@given(arcs_strategy(3))
def test_backbone_ends_at_tips_and_has_arc_length(arcs):
    q = bend_from_arc(*arcs.T)
    pts = backbone_points(q, 200)
    tips = chain_transforms(q)[:, :3, 3]
    np.testing.assert_allclose(pts[200::200], tips, atol=1e-12)
    length = np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1))
    np.testing.assert_allclose(length, arcs[:, 0].sum(), rtol=1e-4)
    frames = frames_along_backbone(q, 200)
    np.testing.assert_allclose(frames[:, :3, 3], pts, atol=1e-12)


def test_feature_points_offset_in_tip_frame():
    q = bend_from_arc(np.array([0.1]), np.array([10.0]), np.array([0.0]))
    pose = chain_transforms(q)[0]
    np.testing.assert_allclose(feature_points(q, [0, 0.02, 0])[0], pose[:3, 3] + pose[:3, 1] * 0.02)
