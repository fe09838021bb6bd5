"""Placeholder (being implemented)."""

from ..solver import Solver


class ClarabelCvxpy(Solver):
    """Placeholder."""

    def solve(self, problem):
        raise NotImplementedError


class SCSCvxpy(ClarabelCvxpy):
    """Placeholder."""


class MosekCvxpy(ClarabelCvxpy):
    """Placeholder."""

    @classmethod
    def available(cls):
        return False
