"""The Plant interface: a discrete-time system ``x(k+1) = f(k, x(k), u(k))``.

It follows python-control's discrete-time convention (``updfcn(t, x, u, params)`` returns the
next state). Any ``control.NonlinearIOSystem`` with ``dt=True``, or a discrete
``control.StateSpace``, is accepted wherever a plant is expected: see
:func:`efuzzy.plants.adapters.as_plant`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from ._validation import as_vector
from .base import Component

__all__ = ["Plant"]


class Plant(Component, ABC):
    """A discrete-time plant.

    Subclasses set ``n_states`` and ``n_inputs`` and implement :meth:`step`. ``x0`` is the
    default initial state and ``equilibrium`` the documented equilibrium the plant is usually
    regulated to (the origin unless a subclass says otherwise).
    """

    n_states: int
    n_inputs: int
    _x0: tuple[float, ...] | None = None

    @property
    def x0(self) -> np.ndarray:
        """Default initial state (a fresh copy; zeros unless the plant sets one)."""
        return np.zeros(self.n_states) if self._x0 is None else np.array(self._x0)

    @x0.setter
    def x0(self, value: Any) -> None:
        """Set the default initial state, validated as a finite vector of ``n_states``."""
        self._x0 = None if value is None else tuple(
            as_vector("x0", value, self.n_states).tolist()
        )

    @property
    def equilibrium(self) -> np.ndarray:
        """An equilibrium of the unforced plant (the origin for controlled Henon, eq. hen2)."""
        return np.zeros(self.n_states)

    @abstractmethod
    def step(self, k: int, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Next state ``x(k+1)`` from step index ``k``, state ``x(k)`` and input ``u(k)``."""

    def measure(self, k: int, x: np.ndarray) -> np.ndarray:
        """What the sensors report of state ``x(k)`` (all states, ``y = x``, as in the paper).

        Override to model sensor faults: a non-finite entry is a missing sample, which the
        closed loop rejects or skips according to its ``on_invalid`` policy.
        """
        return x
