"""The Lorenz system, sampled with a fixed-step Runge-Kutta integrator and a zero-order hold."""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence

import numpy as np

from .._validation import check_int, check_range
from ..plant import Plant

__all__ = ["Lorenz"]


class Lorenz(Plant):
    """Lorenz (1963) system with an additive input on the first equation::

        dx1/dt = sigma (x2 - x1) + u
        dx2/dt = x1 (r - x3) - x2
        dx3/dt = x1 x2 - b x3

    sampled every ``dt`` time units: :meth:`step` holds ``u(k)`` constant over
    ``[k dt, (k + 1) dt)`` (zero-order hold) and integrates with ``substeps`` classical
    fourth-order Runge-Kutta steps of length ``h = dt / substeps`` (global error
    ``O(h^4)``). The sampled plant's input matrix is not ``e1`` but, to first order,
    ``dt e1`` (``B_d = dt e1 + dt^2 / 2 J e1 + ...``, ``J`` the Jacobian); a learner needs
    that ``B`` configured, or must learn it.

    For sigma = 10, r = 28, b = 8/3 the orbit lies on the butterfly attractor, spanning
    about x1, x2 in [-20, 20] and x3 in [0, 50]. The unforced system has the equilibria
    ``0`` and ``C+- = (+-q, +-q, r - 1)``, ``q = sqrt(b (r - 1))`` (both unstable for
    r = 28); :attr:`equilibrium` is ``C+`` = [8.4853, 8.4853, 27] with ``u* = 0``. The
    Jacobian there with ``B = e1`` is controllable (for ``q != 0``, i.e. ``r != 1``).

    Parameters
    ----------
    sigma : float > 0
        Prandtl number (default 10).
    r : float > 0
        Rayleigh number relative to its critical value (default 28).
    b : float > 0
        Geometric factor (default 8/3).
    dt : float > 0
        Sampling step in time units (default 0.01).
    substeps : int >= 1
        Runge-Kutta steps per sampling step (default 1).
    x0 : sequence of 3 floats
        Default initial state (default [1, 1, 1]).
    """

    n_states = 3
    n_inputs = 1

    def __init__(
        self,
        sigma: float = 10.0,
        r: float = 28.0,
        b: float = 8.0 / 3.0,
        dt: float = 0.01,
        substeps: int = 1,
        x0: Sequence[float] = (1.0, 1.0, 1.0),
    ) -> None:
        self.sigma = check_range("sigma", sigma, 0.0, low_open=True)
        self.r = check_range("r", r, 0.0, low_open=True)
        self.b = check_range("b", b, 0.0, low_open=True)
        self.dt = check_range("dt", dt, 0.0, low_open=True)
        self.substeps = check_int("substeps", substeps, low=1)
        self.x0 = x0

    def equilibria(self) -> np.ndarray:
        """(3, 3) equilibria of the unforced system, one per row: ``C+``, ``C-``, origin.

        ``C+-`` are real only for ``r >= 1``; for ``r < 1`` the origin is the only one and
        is returned alone.
        """
        if self.r < 1.0:
            return np.zeros((1, 3))
        q = math.sqrt(self.b * (self.r - 1.0))
        return np.array([[q, q, self.r - 1.0], [-q, -q, self.r - 1.0], [0.0, 0.0, 0.0]])

    @property
    def equilibrium(self) -> np.ndarray:
        """``C+ = (q, q, r - 1)``, ``q = sqrt(b (r - 1))`` (the origin if ``r < 1``)."""
        return self.equilibria()[0]

    def derivative(self, x: Sequence[float], u: float) -> tuple[float, float, float]:
        """Right-hand side of the Lorenz equations at state ``x`` and input ``u``."""
        x1, x2, x3 = x
        return (
            self.sigma * (x2 - x1) + u,
            x1 * (self.r - x3) - x2,
            x1 * x2 - self.b * x3,
        )

    def step(self, k: int, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        f, v = self.derivative, float(u[0])
        h = self.dt / self.substeps
        s = tuple(float(xi) for xi in x)
        for _ in range(self.substeps):
            k1 = f(s, v)
            k2 = f([si + 0.5 * h * di for si, di in zip(s, k1, strict=True)], v)
            k3 = f([si + 0.5 * h * di for si, di in zip(s, k2, strict=True)], v)
            k4 = f([si + h * di for si, di in zip(s, k3, strict=True)], v)
            s = tuple(
                si + h / 6.0 * (a + 2.0 * b2 + 2.0 * c + d)
                for si, a, b2, c, d in zip(s, k1, k2, k3, k4, strict=True)
            )
        return np.array(s)

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict]:
        yield {}
        yield {"dt": 0.02, "substeps": 4, "x0": (-8.0, 8.0, 27.0)}
