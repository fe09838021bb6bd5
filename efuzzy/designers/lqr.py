"""Placeholder (being implemented)."""

from ..designer import Designer


class LQR(Designer):
    """Placeholder."""

    def design(self, rule_base, x, rules, solver=None):
        raise NotImplementedError
