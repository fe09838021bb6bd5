"""Clarabel called through its own Python API, without cvxpy: efuzzy's default, fast path.

The :class:`~efuzzy.lmi.LMIProblem` standard form maps one to one onto Clarabel's
``min q.y  s.t.  A y + s = b, s in K``: ``A = -G``, ``b = g0 - target svec(I)`` and one
``PSDTriangleConeT(d_b)`` per block (efuzzy's svec *is* Clarabel's triangle layout). No
modelling layer, no copies beyond ``-G``.

Persistent solvers: problems built from the same template share an
:class:`~efuzzy.lmi.LMIStructure`; for each structure (LRU of ``cache_size``; with and
without an objective apart) one ``clarabel.DefaultSolver`` is set up once and later calls
only ``update`` its data.
Equilibration is off by default: then an updated solver is bit-for-bit the same as a fresh
one (measured), so a design never depends on which designs ran before it.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Iterator
from typing import Any, ClassVar

import numpy as np
import scipy.sparse as sp

from .._validation import check_int, check_range
from ..lmi import LMIProblem, LMIStructure
from ..lmi.certificate import check
from ..solver import Solver
from ..types import Solution, Status

__all__ = ["ClarabelDirect", "CLARABEL_STATUS"]

#: Clarabel's native statuses -> canonical ones. Limits and stalls still return the last
#: iterate as ``inaccurate``: the certificate, not the status, decides whether it is usable.
CLARABEL_STATUS: dict[str, Status] = {
    "Solved": Status.OPTIMAL,
    "AlmostSolved": Status.INACCURATE,
    "MaxIterations": Status.INACCURATE,
    "MaxTime": Status.INACCURATE,
    "InsufficientProgress": Status.INACCURATE,
    "CallbackTerminated": Status.INACCURATE,
    "PrimalInfeasible": Status.INFEASIBLE,
    "AlmostPrimalInfeasible": Status.INFEASIBLE,
    "DualInfeasible": Status.ERROR,
    "AlmostDualInfeasible": Status.ERROR,
    "NumericalError": Status.ERROR,
    "Unsolved": Status.ERROR,
}


class ClarabelDirect(Solver):
    """Clarabel's interior-point method on the LMI problem, no modelling layer.

    Parameters
    ----------
    max_iter : int >= 1
        Iteration cap.
    time_limit : float > 0
        Wall-time cap in seconds.
    tol : float > 0
        Feasibility and gap tolerances (``tol_feas``, ``tol_gap_abs``, ``tol_gap_rel``) of
        problems with an objective.
    feasibility_tol : float > 0 or None
        The same tolerances for feasibility problems (no objective: every LMI designer's).
        Any point that passes the certificate solves them, so driving the duality gap to
        ``tol`` buys nothing there. Default ``1e-6``: over all 254 runs of the five studies
        in ``studies/`` it changed no settling time and no certified fraction and saved
        15--20 % of the solver time on Table 2 (``1e-4`` saves 25--30 % but changed one
        Lorenz run's settling; ``docs/performance.md``). None: use ``tol``. Infeasibility
        tolerances stay Clarabel's own.
    persistent : bool
        Reuse one solver per problem structure and update its data (see the module doc).
    equilibrate : bool
        Clarabel's Ruiz equilibration; off keeps persistent solves history-independent.
    cache_size : int >= 1
        Number of problem structures with a persistent solver kept (LRU).
    early_stop : int >= 0
        Feasibility problems (no objective) only: stop the interior-point method after this
        many iterations and return the iterate if it already passes the certificate
        (:func:`efuzzy.lmi.certificate.check`); otherwise solve again to Clarabel's own
        termination, exactly as with ``early_stop=0`` (off, the default). Safe because any
        point that passes the certificate solves the LMI problem; see ``docs/performance.md``
        for what it changes in the closed loop.
    """

    capabilities: ClassVar[frozenset[str]] = frozenset({"sdp", "objective", "persistent"})

    def __init__(
        self,
        max_iter: int = 100,
        time_limit: float = 1.0,
        tol: float = 1e-8,
        feasibility_tol: float | None = 1e-6,
        persistent: bool = True,
        equilibrate: bool = False,
        cache_size: int = 16,
        early_stop: int = 0,
    ) -> None:
        self.max_iter = check_int("max_iter", max_iter, 1)
        self.time_limit = check_range("time_limit", time_limit, 0.0, low_open=True)
        self.tol = check_range("tol", tol, 0.0, 1.0, low_open=True)
        self.feasibility_tol = None if feasibility_tol is None else check_range(
            "feasibility_tol", feasibility_tol, 0.0, 1.0, low_open=True
        )
        self.persistent = bool(persistent)
        self.equilibrate = bool(equilibrate)
        self.cache_size = check_int("cache_size", cache_size, 1)
        self.early_stop = check_int("early_stop", early_stop, 0)
        self._cache: OrderedDict[tuple[LMIStructure, bool], Any] = OrderedDict()

    def __getstate__(self) -> dict[str, Any]:
        """Pickle without the persistent native solvers (Clarabel's cannot be pickled); they
        are set up again on the next solve, which with ``equilibrate=False`` gives the same
        point bit for bit, so a resumed run replays an uninterrupted one."""
        state = self.__dict__.copy()
        state["_cache"] = OrderedDict()
        return state

    @classmethod
    def available(cls) -> bool:
        try:
            import clarabel  # noqa: F401
        except ImportError:
            return False
        return True

    def _settings(self, feasibility: bool = False):
        """Clarabel's settings for a problem without (``feasibility``) or with an objective."""
        import clarabel

        s = clarabel.DefaultSettings()
        s.verbose = False
        s.max_iter = self.max_iter
        s.time_limit = self.time_limit
        tol = self.feasibility_tol if feasibility and self.feasibility_tol is not None else self.tol
        s.tol_feas = s.tol_gap_abs = s.tol_gap_rel = tol
        s.equilibrate_enable = self.equilibrate
        # data updates need the problem exactly as given
        s.presolve_enable = False
        s.chordal_decomposition_enable = False
        s.input_sparse_dropzeros = False
        return s

    def _setup(self, problem: LMIProblem, q: np.ndarray, b: np.ndarray):
        import clarabel

        st = problem.structure
        A = sp.csc_matrix((-problem.G_data, st.indices, st.indptr), shape=(st.n_rows, st.n_var))
        P = sp.csc_matrix((st.n_var, st.n_var))
        cones = [clarabel.PSDTriangleConeT(int(d)) for d in st.block_sizes]
        settings = self._settings(feasibility=problem.objective is None)
        return clarabel.DefaultSolver(P, q, A, b, cones, settings)

    def _backend(self, problem: LMIProblem, q: np.ndarray, b: np.ndarray):
        if not self.persistent:
            return self._setup(problem, q, b)
        key = (problem.structure, problem.objective is None)
        solver = self._cache.get(key)
        if solver is None:
            solver = self._setup(problem, q, b)
            self._cache[key] = solver
            while len(self._cache) > self.cache_size:
                self._cache.popitem(last=False)
        elif problem.objective is None:  # q stays the zero vector it was set up with
            self._cache.move_to_end(key)
            solver.update(A=-problem.G_data, b=b)
        else:
            self._cache.move_to_end(key)
            solver.update(q=q, A=-problem.G_data, b=b)
        return solver

    def _run(self, solver: Any, problem: LMIProblem) -> tuple[Any, bool]:
        """Clarabel's solution, and whether it is an early-stopped iterate that certifies."""
        early = self.early_stop if problem.objective is None else 0
        if early:
            solver.set_termination_callback(lambda info: info.iterations >= early)
            try:
                sol = solver.solve()
            finally:
                solver.unset_termination_callback()
            if str(sol.status) != "CallbackTerminated":  # finished within the budget
                return sol, False
            y = np.array(sol.x, dtype=float)
            if y.shape == (problem.n_var,) and np.isfinite(y).all() and check(problem, y).ok:
                return sol, True
        return solver.solve(), False

    def solve(self, problem: LMIProblem) -> Solution:
        """Solve ``problem``; never raises for solver failures (``Status.ERROR``)."""
        st = problem.structure
        q = np.zeros(st.n_var) if problem.objective is None else problem.objective
        b = problem.g0 - problem.target * st.identity_svec
        t0 = time.perf_counter()
        try:
            solver = self._backend(problem, q, b)
            sol, stopped = self._run(solver, problem)
        except BaseException as exc:  # noqa: BLE001 - Rust panics derive from BaseException
            if isinstance(exc, (KeyboardInterrupt, SystemExit, GeneratorExit)):
                raise
            self._cache.pop((st, problem.objective is None), None)
            return Solution(
                Status.ERROR, None, self.name or "clarabel-direct", "exception",
                time.perf_counter() - t0, 0, f"{type(exc).__name__}: {exc}",
            )
        elapsed = time.perf_counter() - t0
        native = str(sol.status)
        status = Status.OPTIMAL if stopped else CLARABEL_STATUS.get(native, Status.ERROR)
        y = np.array(sol.x, dtype=float) if status.has_solution else None
        if y is not None and (y.shape != (st.n_var,) or not np.isfinite(y).all()):
            status, y = Status.ERROR, None
        if stopped:
            message = f"early stop after {sol.iterations} iterations: the iterate certifies"
        elif status in (Status.OPTIMAL, Status.INFEASIBLE):
            message = ""
        else:
            message = "the certificate decides"
        return Solution(
            status, y, self.name or "clarabel-direct", native, elapsed, int(sol.iterations),
            message,
        )

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict[str, Any]]:
        yield {}
        yield {"persistent": False, "equilibrate": True}
        yield {"early_stop": 1}
