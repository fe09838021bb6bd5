"""Fault injection: solvers and sensors that fail on purpose, seeded.

* :class:`FaultySolver` -- a seeded solver wrapper that, at a given rate, raises, "times
  out", returns an inaccurate or an unknown status, or claims optimality for a garbage,
  perturbed or non-finite point. The delay of a time-out is simulated (reported, not slept).
* :class:`SensorFaults` -- a plant wrapper whose :meth:`~efuzzy.plant.Plant.measure` drops
  samples to NaN or +-inf at a given rate, deterministically in ``(seed, k)``.

What a run with injected faults did is checked independently by :mod:`efuzzy.testing.audit`.

>>> from efuzzy.testing.faults import FaultySolver
>>> solver = FaultySolver("clarabel-direct", rate=0.3, seed=1)  # doctest: +SKIP
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterator, Sequence
from typing import Any, ClassVar

import numpy as np

from .. import registry
from .._validation import check_int, check_range
from ..errors import ValidationError
from ..plant import Plant
from ..solver import Solver
from ..types import Solution, Status

__all__ = ["SOLVER_FAULTS", "SENSOR_FAULTS", "SolverFault", "FaultySolver", "SensorFaults"]

#: Faults :class:`FaultySolver` injects.
SOLVER_FAULTS = ("raise", "timeout", "inaccurate", "unknown", "garbage", "perturb", "nan")
#: Values :class:`SensorFaults` replaces a measured entry with.
SENSOR_FAULTS = ("nan", "inf", "-inf")


class SolverFault(RuntimeError):
    """The exception :class:`FaultySolver` raises for an injected ``"raise"`` fault."""


def _choices(name: str, values: Any, valid: Sequence[str]) -> tuple[str, ...]:
    if isinstance(values, str) or not isinstance(values, Sequence) or not values:
        raise ValidationError(f"{name} must be a non-empty sequence of {', '.join(valid)}; got "
                              f"{values!r}")
    bad = [v for v in values if v not in valid]
    if bad:
        raise ValidationError(f"{name}: unknown fault(s) {bad}; valid: {', '.join(valid)}")
    return tuple(values)


class FaultySolver(Solver):
    """A solver that fails at random (seeded), for fault-injection tests.

    Each call draws a fault with probability ``rate``, uniformly among ``faults``:

    ``"raise"``
        raise :class:`SolverFault` (a crashing backend; solvers must not raise).
    ``"timeout"``
        ``Status.ERROR`` with native status ``"MaxTime"`` and ``solve_time = delay`` (the
        delay is reported, not slept).
    ``"inaccurate"``
        ``Status.INACCURATE`` with the wrapped solver's point perturbed by ``scale``.
    ``"unknown"``
        ``Status.ERROR`` with an unknown native status, yet carrying the wrapped solver's
        point (a consumer must trust the status, not the presence of ``y``).
    ``"garbage"``
        ``Status.OPTIMAL`` with a random point (of the wrong length one time in four).
    ``"perturb"``
        ``Status.OPTIMAL`` with the wrapped solver's point perturbed by ``scale``.
    ``"nan"``
        ``Status.OPTIMAL`` with a point containing NaN and inf.

    Otherwise the call goes to the wrapped solver unchanged.

    Parameters
    ----------
    solver : the wrapped solver (registry name, class or instance).
    rate : float in [0, 1], probability of a fault per call.
    faults : the kinds to draw from (default: all of :data:`SOLVER_FAULTS`).
    seed : int >= 0, seed of the fault generator.
    delay : float > 0, simulated seconds a time-out reports.
    scale : float > 0, relative size of the perturbations.

    Attributes
    ----------
    calls : number of ``solve`` calls.
    injected : :class:`collections.Counter` of the faults injected, by kind.
    """

    capabilities: ClassVar[frozenset[str]] = frozenset({"sdp"})

    def __init__(
        self,
        solver: Any = "clarabel-direct",
        rate: float = 0.3,
        faults: Sequence[str] = SOLVER_FAULTS,
        seed: int = 0,
        delay: float = 30.0,
        scale: float = 0.05,
    ) -> None:
        self.solver = registry.make("solver", solver)
        self.rate = check_range("rate", rate, 0.0, 1.0)
        self.faults = _choices("faults", faults, SOLVER_FAULTS)
        self.seed = check_int("seed", seed, 0)
        self.delay = check_range("delay", delay, 0.0, low_open=True)
        self.scale = check_range("scale", scale, 0.0, low_open=True)
        self.capabilities = type(self.solver).capabilities
        self._rng = np.random.default_rng(self.seed)
        self.calls = 0
        self.injected: Counter[str] = Counter()

    def _label(self) -> str:
        return f"faulty({self.solver.name or type(self.solver).__name__})"

    def _perturbed(self, y: np.ndarray | None, n_var: int) -> np.ndarray:
        base = np.zeros(n_var) if y is None else y
        return base + self.scale * (np.abs(base) + 1.0) * self._rng.standard_normal(n_var)

    def solve(self, problem: Any) -> Solution:
        """Solve through the wrapped solver, or inject a fault (see the class docstring)."""
        self.calls += 1
        draw = self._rng.random()
        kind = self.faults[int(self._rng.integers(len(self.faults)))]
        if draw >= self.rate:
            with self.solver.time_limited(self.call_time_limit):
                return self.solver.solve(problem)
        self.injected[kind] += 1
        label, n_var = self._label(), problem.structure.n_var
        if kind == "raise":
            raise SolverFault(f"injected fault: {label} crashed on call {self.calls}")
        if kind == "timeout":
            return Solution(Status.ERROR, None, label, "MaxTime", self.delay, 0,
                            f"time limit reached after {self.delay:g} s (injected)")
        if kind == "garbage":
            size = n_var if self._rng.random() < 0.75 else int(self._rng.integers(0, 2 * n_var))
            return Solution(Status.OPTIMAL, 10.0 * self._rng.standard_normal(size), label,
                            "Solved", 0.0, 0, "garbage point (injected)")
        if kind == "nan":
            y = self._rng.standard_normal(n_var)
            y[self._rng.integers(n_var, size=2)] = (np.nan, np.inf)
            return Solution(Status.OPTIMAL, y, label, "Solved", 0.0, 0,
                            "non-finite point (injected)")
        with self.solver.time_limited(self.call_time_limit):
            sol = self.solver.solve(problem)
        if kind == "unknown":
            return Solution(Status.ERROR, sol.y, label, "Unknown(42)", sol.solve_time,
                            sol.iterations, "unknown native status (injected)")
        status = Status.INACCURATE if kind == "inaccurate" else Status.OPTIMAL
        return Solution(status, self._perturbed(sol.y, n_var), label, sol.native_status,
                        sol.solve_time, sol.iterations, f"{kind} point (injected)")

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict[str, Any]]:
        yield {"rate": 0.0}


class SensorFaults(Plant):
    """A plant whose sensors drop samples: ``measure`` returns NaN or +-inf at random.

    Whether step ``k`` is faulty depends only on ``(seed, k)`` (:meth:`is_faulty`), so runs
    replay exactly and a resumed run sees the same faults. A faulty sample has one entry (or,
    with ``all_entries``, every entry) replaced by a value drawn from ``values``.

    Parameters
    ----------
    plant : the wrapped plant (registry name, class or instance).
    rate : float in [0, 1], probability that a step's measurement is faulty.
    values : replacement values to draw from (:data:`SENSOR_FAULTS`).
    seed : int >= 0.
    all_entries : corrupt every entry of a faulty sample instead of one.
    """

    def __init__(
        self,
        plant: Any = "henon",
        rate: float = 0.05,
        values: Sequence[str] = SENSOR_FAULTS,
        seed: int = 0,
        all_entries: bool = False,
    ) -> None:
        from ..plants.adapters import as_plant

        self.plant = as_plant(plant)
        self.rate = check_range("rate", rate, 0.0, 1.0)
        self.values = _choices("values", values, SENSOR_FAULTS)
        self.seed = check_int("seed", seed, 0)
        self.all_entries = bool(all_entries)
        self.n_states, self.n_inputs = self.plant.n_states, self.plant.n_inputs

    @property
    def x0(self) -> np.ndarray:
        return self.plant.x0

    @property
    def equilibrium(self) -> np.ndarray:
        return self.plant.equilibrium

    def step(self, k: int, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.plant.step(k, x, u)

    def _draw(self, k: int) -> tuple[bool, np.random.Generator]:
        rng = np.random.default_rng((self.seed, int(k)))
        return bool(rng.random() < self.rate), rng

    def is_faulty(self, k: int) -> bool:
        """Whether the measurement at step ``k`` is corrupted."""
        return self._draw(k)[0]

    def measure(self, k: int, x: np.ndarray) -> np.ndarray:
        """The wrapped plant's measurement, with the faults of step ``k`` injected."""
        y = np.array(self.plant.measure(k, x), dtype=float)
        faulty, rng = self._draw(k)
        if faulty:
            idx = np.arange(y.size) if self.all_entries else rng.integers(y.size, size=1)
            y[idx] = [float(self.values[int(rng.integers(len(self.values)))]) for _ in idx]
        return y

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict[str, Any]]:
        yield {"rate": 0.0}
