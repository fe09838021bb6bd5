"""The Learner interface: an evolving state-space model learnt one sample at a time.

River's per-sample style: :meth:`Learner.learn_one` consumes one transition
``(x(k), u(k), x(k+1))``; :meth:`Learner.predict_one` gives the one-step estimate
``x~(k+1)``; :meth:`Learner.rule_base` returns the read-only snapshot that is all a designer
ever sees. :meth:`Learner.n_active` counts the rules active at a state; its default asks the
snapshot, and a learner that can answer without one overrides it (the closed loop records the
count at every step). :attr:`Learner.changes` lists the abrupt changes the last
:meth:`~Learner.learn_one` detected (:mod:`efuzzy.change`); a learner without a change
detector has none.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from .base import Component
from .types import RuleBase

__all__ = ["Learner"]


class Learner(Component, ABC):
    """An evolving fuzzy state-space learner."""

    @abstractmethod
    def learn_one(self, x: np.ndarray, u: np.ndarray, x_next: np.ndarray) -> None:
        """Learn from one transition. Invalid input raises and leaves the learner unchanged."""

    @abstractmethod
    def predict_one(self, x: np.ndarray, u: np.ndarray) -> np.ndarray | None:
        """One-step estimate ``x~(k+1)``, eq. (outest); None before any rule exists."""

    @abstractmethod
    def rule_base(self) -> RuleBase:
        """Read-only snapshot of the current rules (membership, local models, revisions)."""

    @property
    @abstractmethod
    def n_rules(self) -> int:
        """Current number of rules ``c``."""

    def n_active(self, x: np.ndarray) -> int:
        """Number of rules active at ``x`` (``mu^ir > 0``): ``rule_base().active(x).size``.

        Override where a cheaper answer exists (SS-FBeM reuses the evaluation of its last
        :meth:`predict_one`).
        """
        rb = self.rule_base()
        return int(rb.active(x).size) if rb.n_rules else 0

    @property
    def changes(self) -> tuple:
        """:class:`~efuzzy.change.ChangeEvent` s detected by the last :meth:`learn_one`."""
        return ()
