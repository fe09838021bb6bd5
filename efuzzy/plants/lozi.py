"""The Lozi map, a piecewise-linear relative of the Henon map, with an input on ``x1``."""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np

from .._validation import check_range
from ..errors import ValidationError
from ..plant import Plant

__all__ = ["Lozi"]


class Lozi(Plant):
    """Lozi map (Lozi 1978) with an additive input on the first state, in the form of eq. (hen2)::

        x1(k+1) = 1 - a |x1(k)| + x2(k) + u(k)
        x2(k+1) = b x1(k)

    For a = 1.7, b = 0.5 the orbit from [1, 0] is chaotic and spans about
    x1 in [-1.28, 1.34], x2 in [-0.64, 0.67]. The unforced map has the fixed points
    ``x1 = 1 / (1 + a - b) > 0`` and, when ``1 - a - b < 0``, ``x1 = 1 / (1 - a - b) < 0``,
    with ``x2 = b x1`` (for the defaults [0.4545, 0.2273] and [-0.8333, -0.4167]).

    :attr:`equilibrium` is the fixed point with ``x1 > 0``: an equilibrium with ``u* = 0``
    that lies inside a linear piece of the map, where ``(A, B)`` with ``A = [[-a, 1], [b, 0]]``
    and ``B = e1`` is controllable. The origin is an equilibrium too, with ``u* = -1``, but it
    lies on the kink ``x1 = 0`` where the two linear pieces ``A = [[-/+a, 1], [b, 0]]`` meet
    (each piece controllable from ``B = e1`` since ``b != 0``).

    Parameters
    ----------
    a : float > 0
        Slope of the tent term (default 1.7).
    b : float < 1 + a
        Coupling of ``x2`` to ``x1`` (default 0.5); ``b < 1 + a`` keeps the fixed point with
        ``x1 > 0``.
    x0 : sequence of 2 floats
        Default initial state (default [1, 0], as for the Henon map).
    """

    n_states = 2
    n_inputs = 1

    def __init__(self, a: float = 1.7, b: float = 0.5, x0: Sequence[float] = (1.0, 0.0)) -> None:
        self.a = check_range("a", a, 0.0, low_open=True)
        self.b = check_range("b", b)
        if not self.b < 1.0 + self.a:
            raise ValidationError(
                f"b must be < 1 + a = {1.0 + self.a:g} so that the map has a fixed point with "
                f"x1 > 0; got b={b!r}"
            )
        self.x0 = x0

    def fixed_points(self) -> np.ndarray:
        """Fixed points of the unforced map, one per row, the one with ``x1 > 0`` first."""
        x1 = [1.0 / (1.0 + self.a - self.b)]
        if 1.0 - self.a - self.b < 0.0:
            x1.append(1.0 / (1.0 - self.a - self.b))
        x1 = np.array(x1)
        return np.column_stack([x1, self.b * x1])

    @property
    def equilibrium(self) -> np.ndarray:
        """The fixed point with ``x1 > 0`` (``u* = 0``); [0.4545, 0.2273] for the defaults."""
        return self.fixed_points()[0]

    def step(self, k: int, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.array([1.0 - self.a * abs(x[0]) + x[1] + u[0], self.b * x[0]])

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict]:
        yield {}
        yield {"a": 1.4, "b": 0.3, "x0": (0.1, -0.1)}
