"""Conformance checks every :class:`~efuzzy.solver.Solver` must pass.

Canonical LMI problems with known answers, in the spirit of cvxpy's ``solver_test_helpers``:

* ``lambda_max``: ``min t  s.t.  t I - M >= margin I`` has ``t* = lambda_max(M) + target``;
* ``lyapunov``: a Lyapunov LMI of a stable matrix (feasible, ``X = I`` is a solution);
* ``infeasible``: ``x >= 1`` and ``-x >= 1`` -- no point exists, none may certify;
* ``unstabilisable``: the fuzzy-Lyapunov LMIs of a pair ``(A, B)`` with an unreachable
  unstable mode -- a solver must never return a point that certifies.

Usage, for a built-in or a third-party backend::

    from efuzzy.testing.checks_solver import solver_checks

    @pytest.mark.parametrize("name, check", solver_checks(MySolver()))
    def test_my_solver(name, check):
        check()
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..lmi import LMIProblem
from ..lmi.certificate import check
from ..solver import Solver
from ..types import Solution, Status

__all__ = [
    "lambda_max_problem", "lyapunov_problem", "infeasible_problem", "unstabilisable_problem",
    "solver_checks", "check_solver",
]

_M = np.array([[2.0, 1.0, 0.0], [1.0, 3.0, -1.0], [0.0, -1.0, 1.0]])


def lambda_max_problem(M: np.ndarray = _M, margin: float = 1e-6) -> LMIProblem:
    """``min t`` s.t. ``t I - M >= margin I``; optimum ``t = lambda_max(M) + target``."""
    d = M.shape[0]
    return LMIProblem.from_matrices(
        [("t", "scalar", (1, 1))], [("tI-M", -M, np.eye(d)[None])], margin=margin,
        objective=np.ones(1),
    )


def lyapunov_problem(margin: float = 1e-6) -> LMIProblem:
    """Find ``X`` with ``[[X, -(A X)^T], [-A X, X]] > 0`` and ``I - X > 0``.

    ``A`` is Schur (spectral radius 0.6), so ``X = 0.5 I`` is strictly feasible.
    """
    A = np.array([[0.5, 0.2], [-0.1, 0.4]])
    basis = np.array([[[1, 0], [0, 0]], [[0, 1], [1, 0]], [[0, 0], [0, 1]]], dtype=float)
    lyap = np.stack([np.block([[E, -(A @ E).T], [-(A @ E), E]]) for E in basis])
    upper = -basis  # I - X > 0
    return LMIProblem.from_matrices(
        [("X", "sym", (2, 2))],
        [("lyapunov", np.zeros((4, 4)), lyap), ("X<I", np.eye(2), upper)],
        margin=margin,
    )


def infeasible_problem(margin: float = 1e-6) -> LMIProblem:
    """``x - 1 >= margin`` and ``-x - 1 >= margin``: empty."""
    return LMIProblem.from_matrices(
        [("x", "scalar", (1, 1))],
        [("x>=1", -np.ones((1, 1)), np.ones((1, 1, 1))),
         ("x<=-1", -np.ones((1, 1)), -np.ones((1, 1, 1)))],
        margin=margin,
    )


def unstabilisable_problem(margin: float = 1e-6) -> LMIProblem:
    """The fuzzy-Lyapunov LMIs, eq. (LMI1), of ``A = diag(0.5, 1.5)``, ``B = e1``."""
    from ..designers.fuzzy_lyapunov import FuzzyLyapunov
    from .checks_designer import rule_base

    rb = rule_base(np.diag([0.5, 1.5])[None], np.array([[1.0], [0.0]]))
    return FuzzyLyapunov(zeta=None, margin=margin).formulate(rb, np.zeros(2), np.array([0]))


# ------------------------------------------------------------------ helpers
def _fail(name: str, msg: str) -> None:
    raise AssertionError(f"{name}: {msg}")


def _well_formed(name: str, sol: Any, problem: LMIProblem) -> Solution:
    if not isinstance(sol, Solution):
        _fail(name, f"solve() must return a Solution, got {type(sol).__name__}")
    if not isinstance(sol.status, Status):
        _fail(name, f"Solution.status must be a canonical Status, got {sol.status!r}")
    if not (isinstance(sol.solver, str) and sol.solver):
        _fail(name, "Solution.solver must name the backend")
    if not (np.isfinite(sol.solve_time) and sol.solve_time >= 0):
        _fail(name, f"solve_time must be finite and >= 0, got {sol.solve_time!r}")
    if not (isinstance(sol.iterations, (int, np.integer)) and sol.iterations >= 0):
        _fail(name, f"iterations must be an int >= 0, got {sol.iterations!r}")
    if sol.status.has_solution:
        y = sol.y
        if y is None or np.shape(y) != (problem.n_var,) or not np.isfinite(y).all():
            _fail(name, f"a {sol.status.value} solution needs a finite y of length "
                  f"{problem.n_var}")
    return sol


# ------------------------------------------------------------------- checks
def _lambda_max(solver: Solver) -> None:
    name = "lambda_max"
    if "objective" not in solver.capabilities:
        return
    p = lambda_max_problem()
    sol = _well_formed(name, solver.solve(p), p)
    if sol.status is not Status.OPTIMAL:
        _fail(name, f"status {sol.status.value} ({sol.native_status}) on a well-posed SDP")
    want = np.linalg.eigvalsh(_M)[-1] + p.target
    if abs(sol.y[0] - want) > 1e-4 * (1 + abs(want)):
        _fail(name, f"t = {sol.y[0]:.8f}, expected lambda_max + target = {want:.8f}")
    if not check(p, sol.y).ok:
        _fail(name, "the optimal point fails the certificate")


def _feasible_lyapunov(solver: Solver) -> None:
    name = "feasible_lyapunov"
    p = lyapunov_problem()
    sol = _well_formed(name, solver.solve(p), p)
    if not sol.status.has_solution:
        _fail(name, f"a strictly feasible LMI came back {sol.status.value}: {sol.message}")
    cert = check(p, sol.y)
    if not cert.ok:
        _fail(name, f"the returned point fails the certificate: {cert.message}")


def _infeasible(solver: Solver) -> None:
    name = "infeasible"
    for p in (infeasible_problem(), unstabilisable_problem()):
        sol = _well_formed(name, solver.solve(p), p)
        if sol.status.has_solution and check(p, sol.y).ok:
            _fail(name, f"the infeasible problem {p.structure.key} produced a certifying point")


def _badly_scaled(solver: Solver) -> None:
    name = "badly_scaled"
    M = np.diag([1e10, 1.0, 1e-10])
    p = lambda_max_problem(M)
    _well_formed(name, solver.solve(p), p)  # any status, but no exception


def _deterministic(solver: Solver) -> None:
    name = "deterministic"
    p, q = lyapunov_problem(), lambda_max_problem()
    first = solver.solve(p)
    solver.solve(q)  # history must not matter
    second = solver.solve(p)
    if first.status != second.status:
        _fail(name, "the same problem twice gave different statuses")
    if first.y is not None and not np.allclose(first.y, second.y, rtol=1e-8, atol=1e-10):
        _fail(name, "the same problem twice gave different points")


def _shared_structure(solver: Solver) -> None:
    """Problems sharing one structure but not their data are each solved for their own data."""
    name = "shared_structure"
    from ..designers.fuzzy_lyapunov import FuzzyLyapunov
    from .checks_designer import rule_base

    designer = FuzzyLyapunov(zeta=1.5)
    problems = []
    for a11 in (-0.6, 0.9, 0.2):
        A = np.array([[[a11, 1.0], [0.3, 0.0]]])
        problems.append(designer.formulate(
            rule_base(A, np.array([[1.0], [0.0]])), np.array([0.4, 0.1]), np.array([0])
        ))
    if len({id(p.structure) for p in problems}) != 1:
        _fail(name, "test setup: the problems should share one structure")
    for p in problems:
        sol = _well_formed(name, solver.solve(p), p)
        if not (sol.status.has_solution and check(p, sol.y).ok):
            _fail(name, f"feasible problem of a shared structure not solved: {sol.status.value}")


_CHECKS: tuple[tuple[str, Callable[[Solver], None]], ...] = (
    ("lambda_max", _lambda_max),
    ("feasible_lyapunov", _feasible_lyapunov),
    ("infeasible", _infeasible),
    ("badly_scaled", _badly_scaled),
    ("deterministic", _deterministic),
    ("shared_structure", _shared_structure),
)


def _instances(solver: Solver | type[Solver]) -> list[tuple[str, Solver]]:
    if isinstance(solver, type):
        out = []
        for params in solver._unit_test_params():
            label = ",".join(f"{k}={v!r}" for k, v in params.items())
            out.append((f"{solver.__name__}({label})", solver(**params)))
        return out
    return [(repr(solver), solver)]


def solver_checks(solver: Solver | type[Solver]) -> list[tuple[str, Callable[[], Any]]]:
    """``(name, check)`` pairs for ``solver`` (an instance, or a class: one set per
    ``_unit_test_params`` entry); each ``check()`` raises ``AssertionError`` on failure."""
    out = []
    for label, inst in _instances(solver):
        for cname, fn in _CHECKS:
            out.append((f"{label}:{cname}", (lambda f=fn, s=inst: f(s))))
    return out


def check_solver(solver: Solver | type[Solver]) -> None:
    """Run every solver check; raise ``AssertionError`` at the first failure."""
    for _, c in solver_checks(solver):
        c()
