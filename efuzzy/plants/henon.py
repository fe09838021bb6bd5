"""The Henon map with an additive input on the first state, eqs. (hen1)-(hen2)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np

from .._validation import check_range
from ..plant import Plant

__all__ = ["Henon"]


class Henon(Plant):
    """Henon map, eq. (hen2)::

        x1(k+1) = x2(k) + 1 - alpha x1(k)^2 + u(k)
        x2(k+1) = beta x1(k)

    With ``u = 0`` this is eq. (hen1); for alpha = 1.4, beta = 0.3 the orbit from [1, 0] is
    chaotic, with fixed points [0.6314, 0.1894] and [-1.1314, -0.3394] (:meth:`fixed_points`).
    :attr:`equilibrium` is the origin, the paper's control target (section 4.1), held by
    ``u* = -1``.

    Parameters
    ----------
    alpha, beta : map coefficients (defaults 1.4, 0.3, as in the paper).
    x0 : default initial state (default [1, 0]).
    """

    n_states = 2
    n_inputs = 1

    def __init__(
        self, alpha: float = 1.4, beta: float = 0.3, x0: Sequence[float] = (1.0, 0.0)
    ) -> None:
        self.alpha = check_range("alpha", alpha)
        self.beta = check_range("beta", beta)
        self.x0 = x0

    def fixed_points(self) -> np.ndarray:
        """(2, 2) fixed points of the unforced map, one per row."""
        a, b = self.alpha, self.beta
        disc = np.sqrt((1 - b) ** 2 + 4 * a)
        x1 = np.array([(-(1 - b) + disc) / (2 * a), (-(1 - b) - disc) / (2 * a)])
        return np.column_stack([x1, b * x1])

    def step(self, k: int, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.array(
            [x[1] + 1.0 - self.alpha * x[0] * x[0] + u[0], self.beta * x[0]]
        )

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict]:
        yield {}
        yield {"alpha": 1.2, "beta": 0.2, "x0": (0.1, 0.0)}
