"""The generalised 3-D Henon map of Baier and Klein, with an input on ``x1``."""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np

from .._validation import check_range
from ..plant import Plant

__all__ = ["Henon3D"]


class Henon3D(Plant):
    """Generalised Henon map in three dimensions (Baier and Klein 1990)::

        x1(k+1) = a - x2(k)^2 - b x3(k) + u(k)
        x2(k+1) = x1(k)
        x3(k+1) = x2(k)

    The input enters the first equation, ``B = e1``, as in eq. (hen2) and the learner's
    default input matrix. For a = 1.76, b = 0.1 the orbit is hyperchaotic (two positive
    Lyapunov exponents) and spans about [-1.86, 1.94] in every coordinate.

    The unforced map has the fixed points ``x1 = x2 = x3 = s`` with
    ``s^2 + (1 + b) s - a = 0``; :attr:`equilibrium` is the one with ``s > 0``
    ([0.8861, 0.8861, 0.8861] for the defaults, ``u* = 0``). The Jacobian there,
    ``A = [[0, -2 s, -b], [1, 0, 0], [0, 1, 0]]``, with ``B = e1`` is controllable
    (``[B, A B, A^2 B] = [e1, e2, -2 s e1 + e3]``); the same holds at every state, so the origin
    is a controllable equilibrium too, with ``u* = -a``.

    Parameters
    ----------
    a : float > 0
        Constant term (default 1.76).
    b : float
        Coefficient of ``x3`` (default 0.1).
    x0 : sequence of 3 floats
        Default initial state (default [1, 0, 0]).
    """

    n_states = 3
    n_inputs = 1

    def __init__(
        self, a: float = 1.76, b: float = 0.1, x0: Sequence[float] = (1.0, 0.0, 0.0)
    ) -> None:
        self.a = check_range("a", a, 0.0, low_open=True)
        self.b = check_range("b", b)
        self.x0 = x0

    def fixed_points(self) -> np.ndarray:
        """(2, 3) fixed points of the unforced map, one per row, the positive one first."""
        c = 1.0 + self.b
        disc = np.sqrt(c * c + 4.0 * self.a)
        s = np.array([(-c + disc) / 2.0, (-c - disc) / 2.0])
        return np.repeat(s[:, None], 3, axis=1)

    @property
    def equilibrium(self) -> np.ndarray:
        """The fixed point with positive coordinates (``u* = 0``)."""
        return self.fixed_points()[0]

    def step(self, k: int, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.array([self.a - x[1] * x[1] - self.b * x[2] + u[0], x[0], x[1]])

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict]:
        yield {}
        yield {"a": 1.5, "b": 0.2, "x0": (0.1, 0.2, 0.3)}
