"""Placeholder (being implemented)."""

from ..solver import Solver


class ClarabelDirect(Solver):
    """Placeholder."""

    def solve(self, problem):
        raise NotImplementedError
