"""Placeholder (being implemented)."""

from ..solver import Solver


class SolverChain(Solver):
    """Placeholder."""

    def solve(self, problem):
        raise NotImplementedError
