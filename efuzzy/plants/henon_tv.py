"""The Henon map with time-varying coefficients: parameter switches, drifts and actuator faults.

Every coefficient is a *schedule*: a number (constant), or a list of ``[k, value]``
breakpoints, interpolated linearly in ``k`` between breakpoints and held constant before the
first and after the last. A step index given twice is a switch: the first value holds before
it, the second from it on. In a TOML study file::

    [plant]
    name = "henon-tv"

    [plant.params]
    alpha = [[200, 1.4], [400, 1.2]]          # drift 1.4 -> 1.2 over k = 200..400
    constant = [[550, 1.0], [550, 0.85]]      # actuator fault at k = 550 ...
    input_gain = [[550, 1.0], [550, 0.6]]     # ... and 40 % loss of input effectiveness
"""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from .._validation import check_int, check_range
from ..errors import ValidationError
from ..plant import Plant

__all__ = ["Schedule", "TimeVaryingHenon"]

Schedule = float | Sequence[Sequence[float]]
"""A constant, or ``[k, value]`` breakpoints (linear in between; a repeated ``k`` is a switch)."""


class _Breakpoints:
    """A validated schedule, evaluated at integer steps ``k``."""

    def __init__(self, name: str, value: Any, positive: bool) -> None:
        low = 0.0 if positive else None
        if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
            value, bool
        ):
            self.steps: list[int] = [0]
            self.values = [check_range(name, value, low, low_open=positive)]
            self.spec: float | tuple[tuple[int, float], ...] = self.values[0]
            return
        if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or not value:
            raise ValidationError(
                f"{name} must be a number or a non-empty list of [k, value] breakpoints, "
                f"got {value!r}"
            )
        steps, values = [], []
        for i, point in enumerate(value):
            if isinstance(point, (str, bytes)) or not isinstance(point, Sequence) or len(
                point
            ) != 2:
                raise ValidationError(
                    f"{name}[{i}] must be a [k, value] pair, got {point!r}"
                )
            steps.append(check_int(f"{name}[{i}][0] (step k)", point[0], low=0))
            values.append(check_range(f"{name}[{i}][1]", point[1], low, low_open=positive))
        for i in range(1, len(steps)):
            if steps[i] < steps[i - 1]:
                raise ValidationError(
                    f"{name} breakpoints must have non-decreasing steps k, got k={steps[i]} "
                    f"after k={steps[i - 1]}"
                )
            if i >= 2 and steps[i] == steps[i - 2]:
                raise ValidationError(
                    f"{name} gives step k={steps[i]} more than twice; a step may appear at "
                    "most twice (a switch)"
                )
        self.steps, self.values = steps, values
        self.spec = tuple(zip(steps, values, strict=True))

    def __call__(self, k: int) -> float:
        i = bisect_right(self.steps, k)
        if i == 0:
            return self.values[0]
        if i == len(self.steps):
            return self.values[-1]
        k0, k1 = self.steps[i - 1], self.steps[i]
        v0, v1 = self.values[i - 1], self.values[i]
        return v0 + (v1 - v0) * (k - k0) / (k1 - k0)


class TimeVaryingHenon(Plant):
    """Henon map, eq. (hen2), with scheduled coefficients and an input-effectiveness factor::

        x1(k+1) = x2(k) + c(k) - alpha(k) x1(k)^2 + g(k) u(k)
        x2(k+1) = beta(k) x1(k)

    ``c`` is the constant term (1 in eq. (hen2)) and ``g`` the input's effectiveness
    (1 in eq. (hen2)); with every schedule constant at its default this is exactly the
    ``henon`` plant. The step index ``k`` is the one passed to :meth:`step`: the coefficients
    at ``k`` map ``x(k)`` to ``x(k+1)``. See the module docstring for the schedule format.

    :attr:`equilibrium` is the origin: it is the only state that stays an equilibrium however
    the coefficients move (a fixed point off the origin needs ``x2 = beta x1`` for every
    ``beta(k)``), held with ``u*(k) = -c(k) / g(k)``; ``(A, B) = ([[0, 1], [beta, 0]],
    [g, 0]^T)`` there is controllable whenever ``beta != 0``.

    Parameters
    ----------
    alpha : Schedule
        Coefficient of ``x1^2`` (default 1.4).
    beta : Schedule
        Coefficient of ``x1`` in the second equation (default 0.3).
    constant : Schedule
        Constant term ``c(k)`` of the first equation (default 1).
    input_gain : Schedule
        Input effectiveness ``g(k) > 0`` (default 1).
    x0 : sequence of 2 floats
        Default initial state (default [1, 0]).

    Examples
    --------
    An actuator fault at k = 550:

    >>> plant = TimeVaryingHenon(constant=[[550, 1.0], [550, 0.85]],
    ...                          input_gain=[[550, 1.0], [550, 0.6]])
    >>> plant.parameters_at(549)["input_gain"], plant.parameters_at(550)["input_gain"]
    (1.0, 0.6)
    """

    n_states = 2
    n_inputs = 1

    def __init__(
        self,
        alpha: Schedule = 1.4,
        beta: Schedule = 0.3,
        constant: Schedule = 1.0,
        input_gain: Schedule = 1.0,
        x0: Sequence[float] = (1.0, 0.0),
    ) -> None:
        self._alpha = _Breakpoints("alpha", alpha, positive=False)
        self._beta = _Breakpoints("beta", beta, positive=False)
        self._constant = _Breakpoints("constant", constant, positive=False)
        self._gain = _Breakpoints("input_gain", input_gain, positive=True)
        self.alpha, self.beta = self._alpha.spec, self._beta.spec
        self.constant, self.input_gain = self._constant.spec, self._gain.spec
        self.x0 = x0

    def parameters_at(self, k: int) -> dict[str, float]:
        """The coefficients ``alpha, beta, constant, input_gain`` in force at step ``k``."""
        return {
            "alpha": self._alpha(k),
            "beta": self._beta(k),
            "constant": self._constant(k),
            "input_gain": self._gain(k),
        }

    def step(self, k: int, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.array(
            [
                x[1] + self._constant(k) - self._alpha(k) * x[0] * x[0] + self._gain(k) * u[0],
                self._beta(k) * x[0],
            ]
        )

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict]:
        yield {}
        yield {"alpha": [[200, 1.4], [400, 1.2]]}
        yield {
            "constant": [[550, 1.0], [550, 0.85]],
            "input_gain": [[550, 1.0], [550, 0.6]],
            "x0": (0.5, 0.1),
        }
