"""Solver backends: status mapping, caps, failures as statuses, persistence, the chain."""

import clarabel
import cvxpy as cp
import numpy as np
import pytest

import efuzzy
from efuzzy.errors import PluginNotFoundError, ValidationError
from efuzzy.lmi import check
from efuzzy.solver import Solver
from efuzzy.solvers.chain import SolverChain
from efuzzy.solvers.clarabel_direct import CLARABEL_STATUS, ClarabelDirect
from efuzzy.solvers.cvxpy_backend import CVXPY_STATUS, ClarabelCvxpy, MosekCvxpy, SCSCvxpy
from efuzzy.testing.checks_designer import multi_input_rule_base
from efuzzy.testing.checks_solver import (
    infeasible_problem,
    lyapunov_problem,
    unstabilisable_problem,
)
from efuzzy.types import Solution, Status


def _problems():
    d = efuzzy.make("designer", "fuzzy-lyapunov")
    rb = multi_input_rule_base()
    return [d.formulate(rb, np.array([0.1, -0.1, 0.05]) * s, np.array([0, 1])) for s in (1, 2, 3)]


def test_every_native_status_has_a_canonical_one():
    native = {n for n in dir(clarabel.SolverStatus) if n[0].isupper()}
    assert native <= set(CLARABEL_STATUS)
    statuses = {cp.OPTIMAL, cp.OPTIMAL_INACCURATE, cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE,
                cp.UNBOUNDED, cp.UNBOUNDED_INACCURATE, cp.USER_LIMIT, cp.SOLVER_ERROR}
    assert statuses <= set(CVXPY_STATUS)


def test_iteration_cap_is_respected_and_reported_not_raised():
    p = lyapunov_problem()
    sol = ClarabelDirect(max_iter=2, early_stop="off").solve(p)
    assert sol.iterations <= 2 and sol.native_status == "MaxIterations"
    assert sol.status is Status.INACCURATE  # the certificate, not the status, decides
    sol = SCSCvxpy(max_iter=40).solve(unstabilisable_problem())
    assert sol.iterations <= 40
    assert not (sol.status.has_solution and check(unstabilisable_problem(), sol.y).ok)


def test_time_cap_returns_a_solution():
    sol = ClarabelDirect(time_limit=1e-9, persistent=False).solve(lyapunov_problem())
    assert isinstance(sol, Solution) and sol.native_status == "MaxTime"


def test_cvxpy_solver_error_becomes_an_error_status(monkeypatch):
    def boom(self, *args, **kwargs):
        raise cp.SolverError("solver exploded")

    monkeypatch.setattr(cp.Problem, "solve", boom)
    sol = ClarabelCvxpy().solve(lyapunov_problem())
    assert sol.status is Status.ERROR and sol.y is None and "exploded" in sol.message


def test_clarabel_exception_becomes_an_error_status(monkeypatch):
    class Broken:
        def __init__(self, *args):
            raise RuntimeError("bad setup")

    monkeypatch.setattr(clarabel, "DefaultSolver", Broken)
    sol = ClarabelDirect(persistent=False).solve(lyapunov_problem())
    assert sol.status is Status.ERROR and "bad setup" in sol.message


def test_persistent_solver_is_bit_identical_to_a_fresh_one():
    """Equilibration off: data updates never make a design depend on earlier designs."""
    problems = _problems()
    persistent, fresh = ClarabelDirect(), ClarabelDirect(persistent=False)
    seq = [persistent.solve(p).y for p in problems + problems[:1]]
    for p, y in zip(problems + problems[:1], seq, strict=True):
        np.testing.assert_array_equal(y, fresh.solve(p).y)


@pytest.mark.parametrize("cls", [ClarabelCvxpy, SCSCvxpy])
def test_dpp_problem_solves_like_the_rebuilt_one(cls):
    """Both certify; the interior-point method even lands on the same point (SCS stops at
    some boundary point of a non-unique feasible set, so only certification is compared)."""
    problems = _problems()
    dpp, rebuilt = cls(dpp=True), cls()
    for p in problems + problems[:1]:
        a, b = dpp.solve(p), rebuilt.solve(p)
        assert a.status is b.status is Status.OPTIMAL
        assert check(p, a.y).ok and check(p, b.y).ok
        if cls is ClarabelCvxpy:
            np.testing.assert_allclose(a.y, b.y, rtol=1e-4, atol=1e-6)


def test_mosek_is_skipped_cleanly_without_a_licence():
    if not MosekCvxpy.available():
        pytest.skip("MOSEK or its licence is not available here")
    sol = MosekCvxpy().solve(lyapunov_problem())
    assert sol.status is Status.OPTIMAL


class _Scripted(Solver):
    """Returns a fixed status (and a garbage point for OPTIMAL); counts calls."""

    def __init__(self, status: str = "error"):
        self.status = status
        self.calls = 0

    def solve(self, problem):
        self.calls += 1
        st = Status(self.status)
        y = np.full(problem.n_var, -1e3) if st.has_solution else None
        return Solution(st, y, f"scripted-{self.status}", self.status)


def test_chain_falls_back_on_error_and_on_an_uncertified_point():
    p = lyapunov_problem()
    for first in (_Scripted("error"), _Scripted("optimal")):
        sol = SolverChain([first, "clarabel-direct"]).solve(p)
        assert first.calls == 1
        assert sol.solver == "clarabel-direct" and check(p, sol.y).ok
        assert sol.message.startswith(f"scripted-{first.status}")


def test_chain_stops_at_a_proof_of_infeasibility_unless_told_otherwise():
    p = infeasible_problem()
    second = _Scripted("error")
    sol = SolverChain(["clarabel-direct", second]).solve(p)
    assert sol.status is Status.INFEASIBLE and second.calls == 0
    SolverChain(["clarabel-direct", second], retry_infeasible=True).solve(p)
    assert second.calls == 1


def test_chain_without_certificate_requirement_takes_the_first_point():
    first = _Scripted("optimal")
    sol = SolverChain([first, "clarabel-direct"], require_certificate=False).solve(
        lyapunov_problem()
    )
    assert sol.solver == "scripted-optimal"


@pytest.mark.parametrize("solvers, error", [
    ([], ValidationError), ("scs", ValidationError), (["no-such-solver"], PluginNotFoundError),
])
def test_chain_rejects_bad_member_lists(solvers, error):
    with pytest.raises(error):
        SolverChain(solvers)


def test_chain_capabilities_are_those_all_members_share():
    assert "persistent" not in SolverChain(["clarabel-direct", "scs"]).capabilities
    assert "objective" in SolverChain(["clarabel-direct", "scs"]).capabilities


@pytest.mark.parametrize("kwargs, match", [
    ({"max_iter": 0}, "max_iter"), ({"time_limit": 0.0}, "time_limit"), ({"tol": -1.0}, "tol"),
])
def test_solver_parameters_are_validated(kwargs, match):
    for cls in (ClarabelDirect, ClarabelCvxpy):
        with pytest.raises(ValidationError, match=match):
            cls(**kwargs)


@pytest.mark.parametrize("name", ["clarabel-direct", "clarabel", "scs"])
def test_used_solvers_pickle_without_their_caches_and_still_solve(name):
    import pickle

    solver = efuzzy.make("solver", name, **({} if name == "clarabel-direct" else {"dpp": True}))
    p = lyapunov_problem()
    first = solver.solve(p)
    clone = pickle.loads(pickle.dumps(solver))
    assert len(clone._cache) == 0 and len(solver._cache) == 1
    again = clone.solve(p)
    assert again.status is first.status and check(p, again.y).ok


def test_clarabel_options_reach_the_solver_and_bad_ones_are_named():
    p = lyapunov_problem()
    slow = ClarabelDirect(early_stop="off", options={"max_step_fraction": 0.5}).solve(p)
    fast = ClarabelDirect(early_stop="off").solve(p)
    assert check(p, slow.y).ok and slow.iterations > fast.iterations
    with pytest.raises(ValidationError, match="did you mean 'iterative_refinement_enable'"):
        ClarabelDirect(options={"iterative_refinment_enable": False})
    with pytest.raises(ValidationError, match="may not set 'presolve_enable'"):
        ClarabelDirect(options={"presolve_enable": True})
    with pytest.raises(ValidationError, match="invalid value 'x' for 'max_step_fraction'"):
        ClarabelDirect(options={"max_step_fraction": "x"})
