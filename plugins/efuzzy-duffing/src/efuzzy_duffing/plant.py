"""The Duffing map (Holmes 1979) with an additive input on the first state."""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence

import numpy as np
from efuzzy import ValidationError
from efuzzy.plant import Plant

__all__ = ["Duffing"]


def _real(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
        value
    ):
        raise ValidationError(f"{name} must be a finite real number, got {value!r}")
    return float(value)


class Duffing(Plant):
    """Duffing map, a discretised Duffing oscillator (Holmes 1979), with an input::

        x1(k+1) = a x1(k) - x1(k)^3 - b x2(k) + u(k)
        x2(k+1) = x1(k)

    Holmes' map ``x+ = y, y+ = -b x + a y - y^3`` with the states ordered so that the
    input enters the first equation (``B = e1``, efuzzy's default input matrix). For
    a = 2.75, b = 0.2 the orbit from [0.1, 0.1] is chaotic and spans about [-1.71, 1.71] in
    both coordinates.

    The unforced map has the fixed points ``0`` and ``x1 = x2 = +-sqrt(a - b - 1)`` (when
    ``a - b > 1``). :attr:`equilibrium` is the origin, held with ``u* = 0``: a saddle of the
    unforced map (eigenvalues 2.675 and 0.075 for the defaults) whose linearisation
    ``A = [[a, -b], [1, 0]]``, ``B = e1`` is controllable.

    Parameters
    ----------
    a : float
        Linear gain of ``x1`` (default 2.75).
    b : float
        Damping coupling (default 0.2).
    x0 : sequence of 2 floats
        Default initial state (default [0.1, 0.1]).
    """

    n_states = 2
    n_inputs = 1

    def __init__(self, a: float = 2.75, b: float = 0.2, x0: Sequence[float] = (0.1, 0.1)):
        self.a = _real("a", a)
        self.b = _real("b", b)
        try:
            start = np.asarray(x0, dtype=float)
        except (TypeError, ValueError):
            start = np.full(3, np.nan)  # reported below
        if start.shape != (2,) or not np.all(np.isfinite(start)):
            raise ValidationError(f"x0 must be a sequence of 2 finite numbers, got {x0!r}")
        self._x0 = tuple(start.tolist())

    @property
    def x0(self) -> np.ndarray:
        return np.array(self._x0)

    def fixed_points(self) -> np.ndarray:
        """Fixed points of the unforced map, one per row, the origin first."""
        points = [(0.0, 0.0)]
        if self.a - self.b > 1.0:
            s = math.sqrt(self.a - self.b - 1.0)
            points += [(s, s), (-s, -s)]
        return np.array(points)

    def step(self, k: int, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x1 = x[0]
        return np.array([self.a * x1 - x1 * x1 * x1 - self.b * x[1] + u[0], x1])

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict]:
        yield {}
        yield {"a": 2.5, "b": 0.3, "x0": (-0.2, 0.05)}
