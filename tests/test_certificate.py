"""The backend-free certificate: eigenvalues of every block at the returned point."""

import numpy as np
import pytest

from efuzzy.lmi import LMIProblem, check
from efuzzy.lmi.certificate import lyapunov_decrease, spectral_radius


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
