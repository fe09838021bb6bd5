"""The backend-free certificate: eigenvalues of every block at the returned point."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from efuzzy.lmi import LMIProblem, check
from efuzzy.lmi.certificate import closed_loop_check, lyapunov_decrease, spectral_radius


def _scalar_problem(margin=1e-3):
    # blocks: x - 1 >= margin and [[x, 1], [1, x]] >= margin I (lambda_min = x - 1)
    return LMIProblem.from_matrices(
        [("x", "scalar", (1, 1))],
        [("x>=1", -np.ones((1, 1)), np.ones((1, 1, 1))),
         ("2x2", np.array([[0.0, 1.0], [1.0, 0.0]]), np.eye(2)[None])],
        margin=margin,
    )


def test_certificate_accepts_interior_and_records_worst_margin():
    p = _scalar_problem()
    cert = check(p, np.array([3.0]))
    assert cert.ok
    np.testing.assert_allclose(cert.margins, [2.0 - 1e-3, 2.0 - 1e-3])
    assert cert.worst == pytest.approx(2.0 - 1e-3)


def test_certificate_rejects_points_inside_the_margin_and_names_the_block():
    p = _scalar_problem(margin=1e-3)
    cert = check(p, np.array([1.0005]))  # feasible for >= 0, not for >= margin
    assert not cert.ok
    assert cert.worst == pytest.approx(5e-4 - 1e-3)
    assert cert.worst_block in ("x>=1", "2x2") and cert.worst_block in cert.message


@pytest.mark.parametrize("y", [None, np.array([np.nan]), np.array([1.0, 2.0])])
def test_certificate_rejects_missing_or_malformed_points(y):
    cert = check(_scalar_problem(), y)
    assert not cert.ok and cert.worst == -np.inf


def test_lyapunov_decrease_and_spectral_radius():
    G = np.array([[[0.5, 0.0], [0.0, 0.2]], [[1.1, 0.0], [0.0, 0.0]]])
    P = np.broadcast_to(np.eye(2), G.shape)
    dec = lyapunov_decrease(G, P, P)
    assert dec[0] == pytest.approx((1 - 0.25) / 2)  # scaled by trace(P) = 2
    assert dec[1] < 0
    np.testing.assert_allclose(spectral_radius(G), [0.5, 1.1])


def test_memoised_certificate_is_the_same_and_follows_the_point():
    p = _scalar_problem()
    a, b = check(p, np.array([3.0])), check(p, np.array([3.0]))
    assert a is b
    c = check(p, np.array([1.0005]))
    assert not c.ok and check(p, np.array([3.0])).ok
    with pytest.raises(ValueError):  # the data the memo relies on are read-only
        p.G_data[0] = 1.0


def _lyapunov_p(g):
    """P solving G^T P G - P = -I (Schur G): a positive definite P with decrease."""
    n = g.shape[0]
    kron = np.eye(n * n) - np.kron(g.T, g.T)
    return np.linalg.solve(kron, np.eye(n).ravel()).reshape(n, n)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 4), st.floats(0.05, 0.999999))
def test_closed_loop_radius_bound_is_above_the_exact_radius(seed, n, target):
    rng = np.random.default_rng(seed)
    g = rng.standard_normal((3, n, n))
    g *= target / spectral_radius(g)[:, None, None]
    p = np.stack([_lyapunov_p(gi) for gi in g])
    p = 0.5 * (p + np.swapaxes(p, -1, -2))
    decrease, radius = closed_loop_check(g, p, p, 1e-10)
    np.testing.assert_allclose(decrease, lyapunov_decrease(g, p, p), rtol=1e-9, atol=1e-15)
    exact = spectral_radius(g).max()
    assert exact <= radius * (1 + 1e-12) and radius < 1.0


def test_closed_loop_check_falls_back_to_eigenvalues_when_nothing_is_proven():
    # P negative definite: a "decrease" proves nothing (g = 2 is unstable)
    g, p = np.array([[[2.0]]]), np.array([[[-1.0]]])
    decrease, radius = closed_loop_check(g, p, p, 1e-10)
    assert decrease[0] > 0 and radius == pytest.approx(2.0)
    # P_now != P_next: no bound is claimed, the eigenvalues decide
    g = np.array([[[0.5, 0.0], [0.0, 0.9]]])
    decrease, radius = closed_loop_check(g, 2 * np.eye(2)[None], np.eye(2)[None], 1e-10)
    assert radius == pytest.approx(0.9)
    # a decrease too small to clear 1 - tol: the exact radius
    g = np.array([[[1 - 1e-12]]])
    decrease, radius = closed_loop_check(g, np.eye(1)[None], np.eye(1)[None], 1e-10)
    assert radius == pytest.approx(1 - 1e-12, abs=1e-15)
