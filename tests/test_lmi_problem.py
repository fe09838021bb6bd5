"""The backend-neutral LMI problem, its svec layout and the template compiler."""

import numpy as np
import pytest

from efuzzy.errors import ValidationError
from efuzzy.lmi import Binding, BlockFamily, LMIProblem, TemplateProblem
from efuzzy.lmi.svec import smat, svec, svec_dim
from efuzzy.lmi.template import T


def _sym(rng, d):
    m = rng.standard_normal((d, d))
    return m + m.T


def test_svec_is_an_isometry_and_smat_inverts_it():
    rng = np.random.default_rng(0)
    S, U = _sym(rng, 4), _sym(rng, 4)
    assert svec(S).shape == (svec_dim(4),)
    assert np.isclose(svec(S) @ svec(U), np.trace(S @ U))
    np.testing.assert_allclose(smat(svec(S), 4), S)
    # upper triangle, column-major, off-diagonals scaled by sqrt(2) (Clarabel's layout)
    np.testing.assert_allclose(svec(S)[:3], [S[0, 0], np.sqrt(2) * S[0, 1], S[1, 1]])


def test_from_matrices_evaluates_blocks_and_unpacks_variables():
    # F(t, X) = [[t, 0], [0, 1]] + X-block: variables t (scalar), X (sym 2x2)
    F = np.zeros((4, 2, 2))
    F[0] = np.diag([1.0, 0.0])  # t
    F[1] = np.diag([1.0, 0.0])  # X00
    F[2] = np.array([[0.0, 1.0], [1.0, 0.0]])  # X01
    F[3] = np.diag([0.0, 1.0])  # X11
    p = LMIProblem.from_matrices(
        [("t", "scalar", (1, 1)), ("X", "sym", (2, 2))], [("blk", np.eye(2), F)]
    )
    y = np.array([2.0, 1.0, 0.5, 3.0])
    (block,) = p.blocks(y)
    np.testing.assert_allclose(block, np.eye(2) + 2 * F[0] + F[1] + 0.5 * F[2] + 3 * F[3])
    parts = p.unpack(y)
    assert parts["t"] == 2.0
    np.testing.assert_allclose(parts["X"], [[1.0, 0.5], [0.5, 3.0]])
    f0, fk = p.coefficients(0)
    np.testing.assert_allclose(f0, np.eye(2))
    np.testing.assert_allclose(fk, F)
    assert p.target == pytest.approx(10 * p.margin)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"margin": -1.0}, "margin"),
        ({"margin": 1e-3, "target": 1e-4}, "target"),
        ({"objective": np.ones(3)}, "objective"),
    ],
)
def test_problem_rejects_bad_margins_and_objective(kwargs, match):
    with pytest.raises(ValidationError, match=match):
        LMIProblem.from_matrices(
            [("t", "scalar", (1, 1))], [("b", np.zeros((1, 1)), np.ones((1, 1, 1)))], **kwargs
        )


def test_problem_rejects_non_finite_data_and_asymmetric_blocks():
    F = np.ones((1, 1, 1))
    with pytest.raises(ValidationError, match="finite"):
        LMIProblem.from_matrices([("t", "scalar", (1, 1))], [("b", np.full((1, 1), np.nan), F)])
    with pytest.raises(ValidationError, match="symmetric"):
        LMIProblem.from_matrices(
            [("t", "scalar", (1, 1))], [("b", np.array([[0.0, 1.0], [0.0, 0.0]]),
                                         np.zeros((1, 2, 2)))]
        )


def _lyap(A, B, X, Q):
    h = A @ X + B @ Q
    return np.block([[X, -T(h)], [-h, X]])


def _feng_like(A, Xi, Z, Xk):
    h = A @ Z
    return np.block([[Z + T(Z) - Xi, -T(h)], [-h, Xk]])


def test_template_matches_direct_evaluation_including_repeated_variables():
    """G and g0 from the compiled template equal the block function evaluated directly,
    also when one global variable is bound to two local ones (X^i = X^k)."""
    rng = np.random.default_rng(1)
    n, m, c = 2, 1, 2
    fam = BlockFamily("lyap", _lyap, {"A": (n, n), "B": (n, m)},
                      {"X": ("sym", (n, n)), "Q": ("full", (m, n))})
    feng = BlockFamily("feng", _feng_like, {"A": (n, n)},
                       {"Xi": ("sym", (n, n)), "Z": ("full", (n, n)), "Xk": ("sym", (n, n))})
    variables = [(f"X{i}", "sym", (n, n)) for i in range(c)]
    variables += [(f"Q{i}", "full", (m, n)) for i in range(c)] + [("Z", "full", (n, n))]
    pairs = [(0, 0), (0, 1), (1, 0), (1, 1)]
    tp = TemplateProblem(
        variables,
        [("A", (c, n, n)), ("B", (c, n, m))],
        [
            Binding(fam, [{"X": f"X{i}", "Q": f"Q{j}"} for i, j in pairs],
                    [{"A": ("A", i), "B": ("B", i)} for i, _ in pairs], [str(p) for p in pairs]),
            Binding(feng, [{"Xi": "X0", "Z": "Z", "Xk": k} for k in ("X0", "X1")],
                    [{"A": ("A", 1)}] * 2, ["feng00", "feng01"]),
        ],
    )
    A, B = rng.standard_normal((c, n, n)), rng.standard_normal((c, n, m))
    p = tp.problem({"A": A, "B": B}, margin=1e-6)
    y = rng.standard_normal(p.n_var)
    v = p.unpack(y)
    blocks = p.blocks(y)
    for b, (i, j) in enumerate(pairs):
        want = _lyap(A[i][None], B[i][None], v[f"X{i}"][None], v[f"Q{j}"][None])[0]
        np.testing.assert_allclose(blocks[b], want, atol=1e-12)
    for b, k in enumerate(("X0", "X1")):
        want = _feng_like(A[1][None], v["X0"][None], v["Z"][None], v[k][None])[0]
        np.testing.assert_allclose(blocks[4 + b], want, atol=1e-12)
    # same structure object for new data: a backend can keep its setup
    q = tp.problem({"A": 2 * A, "B": B}, margin=1e-6)
    assert q.structure is p.structure
    assert not np.allclose(q.G_data, p.G_data)


def test_template_rejects_wrong_data_shapes_and_bindings():
    fam = BlockFamily("lyap", _lyap, {"A": (2, 2), "B": (2, 1)},
                      {"X": ("sym", (2, 2)), "Q": ("full", (1, 2))})
    with pytest.raises(ValidationError, match="local variable 'Q'"):
        TemplateProblem([("X", "sym", (2, 2))], [("A", (1, 2, 2)), ("B", (1, 2, 1))],
                        [Binding(fam, [{"X": "X"}], [{"A": ("A", 0), "B": ("B", 0)}], ["b"])])
    with pytest.raises(ValidationError, match="local data 'A'"):
        TemplateProblem([("X", "sym", (2, 2)), ("Q", "full", (1, 2))], [("B", (1, 2, 1))],
                        [Binding(fam, [{"X": "X", "Q": "Q"}], [{"A": ("A", 0), "B": ("B", 0)}],
                                 ["b"])])
    tp = TemplateProblem([("X", "sym", (2, 2)), ("Q", "full", (1, 2))],
                         [("A", (1, 2, 2)), ("B", (1, 2, 1))],
                         [Binding(fam, [{"X": "X", "Q": "Q"}], [{"A": ("A", 0), "B": ("B", 0)}],
                                  ["b"])])
    with pytest.raises(ValidationError, match="shape"):
        tp.problem({"A": np.zeros((2, 2)), "B": np.zeros((1, 2, 1))}, margin=0.0)


def test_block_family_rejects_non_bi_affine_and_asymmetric_functions():
    with pytest.raises(ValidationError, match="bi-affine"):
        BlockFamily("sq", lambda a, X: a * a * X, {"a": (1, 1)}, {"X": ("sym", (1, 1))})
    with pytest.raises(ValidationError, match="non-symmetric"):
        BlockFamily("asym", lambda a, X: np.block([[X, a], [0 * a, X]]), {"a": (1, 1)},
                    {"X": ("sym", (1, 1))})
