"""A configurable fallback chain of solvers, e.g. ``clarabel-direct -> scs``.

Members are tried in order; the first whose point passes the backend-free certificate
(:func:`efuzzy.lmi.certificate.check`) -- or, with ``require_certificate=False``, the first
that returns a point at all -- wins. A member that proves infeasibility ends the chain unless
``retry_infeasible`` is set (an interior-point infeasibility certificate is reliable; asking a
first-order method again mostly costs its iteration cap).
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Sequence
from typing import Any, ClassVar

from .. import registry
from ..errors import ValidationError
from ..lmi import LMIProblem
from ..lmi.certificate import check
from ..solver import Solver
from ..types import Solution, Status

__all__ = ["SolverChain"]


class SolverChain(Solver):
    """Try several solvers in turn.

    Parameters
    ----------
    solvers : sequence of registry names, Solver classes or instances
        The members, in order (at least one).
    require_certificate : bool
        Fall through when a member's point fails the certificate.
    retry_infeasible : bool
        Fall through also when a member reports the problem infeasible.
    """

    capabilities: ClassVar[frozenset[str]] = frozenset({"sdp"})

    def __init__(
        self,
        solvers: Sequence[Any] = ("clarabel-direct", "scs"),
        require_certificate: bool = True,
        retry_infeasible: bool = False,
    ) -> None:
        if isinstance(solvers, (str, Solver)) or not isinstance(solvers, Sequence):
            raise ValidationError(
                f"solvers must be a sequence of solver names, classes or instances, "
                f"got {solvers!r}"
            )
        if len(solvers) == 0:
            raise ValidationError("solvers must name at least one solver, got an empty sequence")
        self.solvers = tuple(solvers)
        self.require_certificate = bool(require_certificate)
        self.retry_infeasible = bool(retry_infeasible)
        self._members: list[Solver] = []
        for s in self.solvers:
            self._members.append(registry.make("solver", s))
        caps = frozenset.intersection(*(type(m).capabilities for m in self._members))
        self.capabilities = caps  # the chain can do what every member can

    def solve(self, problem: LMIProblem) -> Solution:
        """The first acceptable member solution (the last one tried if none is).

        A member that raises counts as a ``Status.ERROR`` member (the exception is in the
        message) and the chain moves on: a crashing plug-in never escapes the chain. A
        caller's time limit (:meth:`~efuzzy.solver.Solver.time_limited`) is shared: each
        member gets what the members before it left.
        """
        t0 = time.perf_counter()
        trail, last = [], None
        limit = self.call_time_limit
        for member in self._members:
            budget = None if limit is None else max(limit - (time.perf_counter() - t0), 0.0)
            try:
                with member.time_limited(budget):
                    sol = member.solve(problem)
            except Exception as exc:  # noqa: BLE001 - a member that raises is a failed member
                sol = Solution(Status.ERROR, None, member.name or type(member).__name__,
                               "exception", 0.0, 0, f"{type(exc).__name__}: {exc}")
            last = sol
            accepted = sol.status.has_solution and (
                not self.require_certificate or check(problem, sol.y).ok
            )
            trail.append(f"{sol.solver}:{sol.status.value}" + ("" if accepted or not
                         sol.status.has_solution else "(uncertified)"))
            if accepted or (sol.status is Status.INFEASIBLE and not self.retry_infeasible):
                break
        return Solution(
            last.status, last.y, last.solver, last.native_status, time.perf_counter() - t0,
            last.iterations, " -> ".join(trail) + (f"; {last.message}" if last.message else ""),
        )

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict[str, Any]]:
        yield {}
        yield {"solvers": ["clarabel-direct", "clarabel"], "retry_infeasible": True}
