"""Clarabel called through its own Python API, without cvxpy: efuzzy's default, fast path.

The :class:`~efuzzy.lmi.LMIProblem` standard form maps one to one onto Clarabel's
``min q.y  s.t.  A y + s = b, s in K``: ``A = -G``, ``b = g0 - target svec(I)`` and one
``PSDTriangleConeT(d_b)`` per block (efuzzy's svec *is* Clarabel's triangle layout). No
modelling layer, no copies beyond ``-G``.

Persistent solvers: problems built from the same template share an
:class:`~efuzzy.lmi.LMIStructure`; for each structure (LRU of ``cache_size``) one
``clarabel.DefaultSolver`` is set up once and later calls only ``update`` its data.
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
        Feasibility and gap tolerances (``tol_feas``, ``tol_gap_abs``, ``tol_gap_rel``).
    persistent : bool
        Reuse one solver per problem structure and update its data (see the module doc).
    equilibrate : bool
        Clarabel's Ruiz equilibration; off keeps persistent solves history-independent.
    cache_size : int >= 1
        Number of problem structures with a persistent solver kept (LRU).
    """

    capabilities: ClassVar[frozenset[str]] = frozenset({"sdp", "objective", "persistent"})

    def __init__(
        self,
        max_iter: int = 100,
        time_limit: float = 1.0,
        tol: float = 1e-8,
        persistent: bool = True,
        equilibrate: bool = False,
        cache_size: int = 16,
    ) -> None:
        self.max_iter = check_int("max_iter", max_iter, 1)
        self.time_limit = check_range("time_limit", time_limit, 0.0, low_open=True)
        self.tol = check_range("tol", tol, 0.0, 1.0, low_open=True)
        self.persistent = bool(persistent)
        self.equilibrate = bool(equilibrate)
        self.cache_size = check_int("cache_size", cache_size, 1)
        self._cache: OrderedDict[LMIStructure, Any] = OrderedDict()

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

    def _settings(self):
        import clarabel

        s = clarabel.DefaultSettings()
        s.verbose = False
        s.max_iter = self.max_iter
        s.time_limit = self.time_limit
        s.tol_feas = s.tol_gap_abs = s.tol_gap_rel = self.tol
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
        return clarabel.DefaultSolver(P, q, A, b, cones, self._settings())

    def _backend(self, problem: LMIProblem, q: np.ndarray, b: np.ndarray):
        st = problem.structure
        if not self.persistent:
            return self._setup(problem, q, b)
        solver = self._cache.get(st)
        if solver is None:
            solver = self._setup(problem, q, b)
            self._cache[st] = solver
            while len(self._cache) > self.cache_size:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(st)
            solver.update(q=q, A=-problem.G_data, b=b)
        return solver

    def solve(self, problem: LMIProblem) -> Solution:
        """Solve ``problem``; never raises for solver failures (``Status.ERROR``)."""
        st = problem.structure
        q = np.zeros(st.n_var) if problem.objective is None else problem.objective
        b = problem.g0 - problem.target * st.identity_svec
        t0 = time.perf_counter()
        try:
            solver = self._backend(problem, q, b)
            sol = solver.solve()
        except BaseException as exc:  # noqa: BLE001 - Rust panics derive from BaseException
            if isinstance(exc, (KeyboardInterrupt, SystemExit, GeneratorExit)):
                raise
            self._cache.pop(st, None)
            return Solution(
                Status.ERROR, None, self.name or "clarabel-direct", "exception",
                time.perf_counter() - t0, 0, f"{type(exc).__name__}: {exc}",
            )
        elapsed = time.perf_counter() - t0
        native = str(sol.status)
        status = CLARABEL_STATUS.get(native, Status.ERROR)
        y = np.array(sol.x, dtype=float) if status.has_solution else None
        if y is not None and (y.shape != (st.n_var,) or not np.isfinite(y).all()):
            status, y = Status.ERROR, None
        return Solution(
            status, y, self.name or "clarabel-direct", native, elapsed, int(sol.iterations),
            "" if status in (Status.OPTIMAL, Status.INFEASIBLE) else "the certificate decides",
        )

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict[str, Any]]:
        yield {}
        yield {"persistent": False, "equilibrate": True}
