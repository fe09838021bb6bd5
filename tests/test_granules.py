"""Granule geometry: eqs. (exp), (sss) and (boundc) against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from efuzzy import granules


def _literal_similarity(z, lower, upper):
    """Eq. (sss) written term by term, with the four trapezoid parameters (l, lam, Lam, L)."""
    lam = Lam = 0.5 * (lower + upper)
    n = z.shape[0]
    total = (np.abs(z - lower) + 2 * np.abs(z - lam) + 2 * np.abs(z - Lam)
             + np.abs(z - upper)).sum(axis=1)
    return 1.0 - total / (6.0 * n)


def test_expansion_region_by_hand():
    # granule [0.2, 0.3] with rho = 0.3: E = [L - rho, l + rho] = [0.0, 0.5]
    lower, upper = np.array([[0.2]]), np.array([[0.3]])
    for z, inside in [(0.0, True), (0.5, True), (0.25, True), (-0.01, False), (0.51, False)]:
        assert granules.in_expansion_region(np.array([z]), lower, upper, 0.3)[0] == inside, z


def test_expansion_region_needs_every_dimension():
    lower = np.array([[0.0, 0.0], [1.0, 1.0]])
    upper = lower + 0.1
    z = np.array([0.2, 0.95])  # inside E of rule 0 in x1 only, of rule 1 in x2 only
    assert granules.in_expansion_region(z, lower, upper, 0.2).tolist() == [False, False]
    assert granules.in_expansion_region(np.array([0.2, 0.15]), lower, upper, 0.2).tolist() == [
        True, False]


def test_similarity_by_hand():
    # 1-D, granule (l, lam, Lam, L) = (0, 0.1, 0.1, 0.2), z = 0.3:
    # |0.3| + 2|0.2| + 2|0.2| + |0.1| = 1.2 -> S = 1 - 1.2 / 6 = 0.8
    s = granules.similarity(np.array([0.3]), np.array([[0.0]]), np.array([[0.2]]))
    assert s[0] == pytest.approx(0.8, abs=1e-15)
    # 2-D: dimension 1 as above (1.2), dimension 2 a point granule at 0 and z2 = 0.5 (6 * 0.5)
    s = granules.similarity(np.array([0.3, 0.5]), np.array([[0.0, 0.0]]), np.array([[0.2, 0.0]]))
    assert s[0] == pytest.approx(1.0 - (1.2 + 3.0) / 12.0, abs=1e-15)


def test_similarity_is_one_for_a_matching_point_granule():
    z = np.array([0.4, -0.7])
    assert granules.similarity(z, z[None], z[None])[0] == 1.0


def test_activations_by_hand():
    # two 1-D granules, rho = 0.5; z = 0.3 activates both
    lower, upper = np.array([[0.0], [0.4]]), np.array([[0.2], [0.4]])
    z = np.array([0.3])
    mu, mu_r = granules.activations(z, lower, upper, 0.5)
    s0 = 1 - (0.3 + 4 * 0.2 + 0.1) / 6  # 0.8
    s1 = 1 - (0.1 + 4 * 0.1 + 0.1) / 6  # 0.9
    np.testing.assert_allclose(mu, [s0, s1], atol=1e-15)
    np.testing.assert_allclose(mu_r, [s0 / (s0 + s1), s1 / (s0 + s1)], atol=1e-15)  # (boundc)
    # outside every expansion region: all zero, not NaN
    mu, mu_r = granules.activations(np.array([2.0]), lower, upper, 0.5)
    assert mu.tolist() == [0.0, 0.0] and mu_r.tolist() == [0.0, 0.0]


granule_sets = st.integers(1, 3).flatmap(lambda n: st.tuples(
    st.lists(st.floats(-2, 2), min_size=n, max_size=n),
    st.lists(st.tuples(st.lists(st.floats(-2, 2), min_size=n, max_size=n),
                       st.lists(st.floats(0, 1), min_size=n, max_size=n)),
             min_size=1, max_size=6),
    st.floats(0.01, 0.99),
))


@settings(max_examples=150, deadline=None)
@given(granule_sets)
def test_fused_evaluation_matches_the_literal_equations(data):
    z, rules, rho = data
    z = np.array(z)
    lower = np.array([lo for lo, _ in rules])
    widths = np.array([w for _, w in rules]) * rho
    upper = lower + widths
    s, inside = granules.evaluate(z, lower, upper, rho)
    np.testing.assert_allclose(s, _literal_similarity(z, lower, upper), atol=1e-12)
    # E = [L - rho, l + rho], tested as z - L >= -rho and z - l <= rho: in floating point
    # this (not z >= L - rho) is what keeps L - l <= rho exact after an update
    literal_inside = np.all((z - upper >= -rho) & (z - lower <= rho), axis=1)
    assert inside.tolist() == literal_inside.tolist()
    near = np.all((z >= upper - rho - 1e-12) & (z <= lower + rho + 1e-12), axis=1)
    far = np.all((z >= upper - rho + 1e-12) & (z <= lower + rho - 1e-12), axis=1)
    assert np.all(inside <= near) and np.all(far <= inside)
    mu, mu_r = granules.activations(z, lower, upper, rho)
    # a granule no wider than rho gives S >= 1 - rho > 0 inside its expansion region
    assert np.all(mu[inside] >= 1.0 - rho - 1e-12) and np.all(mu[~inside] == 0.0)
    if inside.any():
        assert mu_r.sum() == pytest.approx(1.0, abs=1e-12)
    else:
        assert not mu_r.any()
