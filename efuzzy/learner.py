"""The Learner interface: an evolving state-space model learnt one sample at a time.

River's per-sample style: :meth:`Learner.learn_one` consumes one transition
``(x(k), u(k), x(k+1))``; :meth:`Learner.predict_one` gives the one-step estimate
``x~(k+1)``; :meth:`Learner.rule_base` returns the read-only snapshot that is all a designer
ever sees. :meth:`Learner.n_active` counts the rules active at a state; its default asks the
snapshot, and a learner that can answer without one overrides it (the closed loop records the
count at every step). :attr:`Learner.changes` lists the abrupt changes the last
:meth:`~Learner.learn_one` detected (:mod:`efuzzy.change`); a learner without a change
detector has none.

Saving (:meth:`Learner.state_dict`, :meth:`Learner.load_state`, :meth:`Learner.from_state`):
a learner that supports it hands out what it has learnt as arrays and JSON values, and
restores them, checked, into a fresh instance built with the same parameters, so that the
restored learner continues bit for bit. :meth:`efuzzy.OnlineController.save` writes that
state with the controller's (:mod:`efuzzy.state`); a learner that does not support it
raises :class:`~efuzzy.errors.StateError` there.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any

import numpy as np

from .base import Component
from .errors import StateError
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

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        """What this learner has learnt, for saving: entry name -> value.

        Values are numpy arrays (``float64``, ``int64`` or ``bool``) or JSON values (None,
        bool, int, finite float, str, and lists or string-keyed dicts of them). The
        parameters are not part of it (:meth:`get_params` gives them). Together they must
        let :meth:`load_state` rebuild a learner that continues bit for bit.

        Raises
        ------
        StateError
            By default: this learner does not support saving.
        """
        raise StateError(
            f"learner {type(self).__name__} does not support saving its state: it implements "
            "no state_dict() / load_state() (see efuzzy.learner.Learner.state_dict)")

    def load_state(self, state: Mapping[str, Any]) -> None:
        """Restore what :meth:`state_dict` returned into this learner.

        The learner must be unfitted and built with the parameters the state was saved
        with. Every entry is checked (shapes consistent with the parameters, finite values,
        symmetric positive definite covariances, non-negative counters); on any problem a
        :class:`~efuzzy.errors.StateError` names the entry and the learner is unchanged.

        Raises
        ------
        StateError
            By default: this learner does not support saving.
        """
        raise StateError(
            f"learner {type(self).__name__} does not support loading a saved state: it "
            "implements no state_dict() / load_state() (see efuzzy.learner.Learner)")

    @classmethod
    def from_state(cls, state: Mapping[str, Any], **params: Any) -> Learner:
        """A learner built with ``params`` that continues from ``state``
        (:meth:`load_state`)."""
        learner = cls(**params)
        learner.load_state(state)
        return learner
