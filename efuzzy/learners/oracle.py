"""``oracle``: the plant's exact linearisation at the current state -- an ORACLE, not a learner.

It is given the plant itself, which no real learner may see, and returns one rule
(:class:`~efuzzy.memberships.GlobalRule`): the linearisation of ``x(k+1) = f(k, x, u)`` at the
current state ``x_c`` (the ``x(k+1)`` of the last transition) and ``u = 0``::

    A = df/dx (k_c, x_c, 0),  B = df/du (k_c, x_c, 0),  a0 = f(k_c, x_c, 0) - A x_c

with ``k_c`` the time index of ``x_c`` (the number of transitions seen). The Jacobians come
from the plant's own ``jacobian(k, x, u) -> (A, B)`` where it defines one, else from central
differences of ``plant.step``. It learns nothing from the data beyond the current state; use
it only for reference ("limit") rows: how well a designer does with a perfect local model.

It works in the plant's coordinates: the samples must be the plant's states (full-state
measurement, setpoint at the origin), and a skipped sample shifts ``k_c`` for a
time-varying plant.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np

from .._validation import check_range
from ..errors import ValidationError
from ..plant import Plant
from ..state import StateReader
from ..types import RuleBase
from ._common import Linearisation, Samples, no_rule, one_rule, unfitted

__all__ = ["PlantOracle"]

#: Default relative step of the central differences, ``eps^(1/3)``.
STEP = float(np.finfo(float).eps ** (1.0 / 3.0))


class PlantOracle(Linearisation):
    """ORACLE: the exact linearisation of the given plant at the current state.

    Not a learner: it sees the plant (module docstring), so it belongs only in reference
    ("limit") rows, never next to the learners as a competitor.

    Parameters
    ----------
    plant : registry name, class, :class:`~efuzzy.plant.Plant` instance or discrete
        python-control system (anything :func:`efuzzy.plants.adapters.as_plant` accepts).
    plant_params : mapping or None
        Parameters of the plant when ``plant`` is a registry name or a class.
    step : float in (0, 1e-2]
        Relative step ``h_j = step * max(1, |v_j|)`` of the central differences (used when
        the plant has no ``jacobian`` method).
    """

    def __init__(self, plant: Any = None, plant_params: Mapping[str, Any] | None = None,
                 step: float = STEP) -> None:
        from ..plants.adapters import as_plant

        if plant is None:
            raise ValidationError(
                "plant must be given: the oracle linearises a known plant (a registry name "
                "such as 'henon', a Plant instance or a python-control system)")
        if plant_params is not None and not isinstance(plant_params, Mapping):
            raise ValidationError(
                f"plant_params must be a mapping of plant parameters or None, got "
                f"{plant_params!r}")
        self.plant = plant
        self.plant_params = None if plant_params is None else dict(plant_params)
        self.step = check_range("step", step, 0.0, 1e-2, low_open=True)
        if isinstance(plant, Plant) and self.plant_params:
            raise ValidationError("plant_params are for a plant given by name or class, not "
                                  "for a Plant instance")
        self._plant = as_plant(plant, **(self.plant_params or {}))
        n, m = int(self._plant.n_states), int(self._plant.n_inputs)
        self._samples = Samples(n, m, None, "the plant's states")
        self._samples.n, self._samples.m = n, m
        self._model: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.revision = 0
        self.n_samples = 0

    def _f(self, k: int, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.asarray(self._plant.step(k, x, u), dtype=float).reshape(-1)

    def _jacobians(self, k: int, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(df/dx, df/du)`` at ``(k, x, u)``: the plant's own, else central differences."""
        own = getattr(self._plant, "jacobian", None)
        if callable(own):
            A, B = own(k, x, u)
            return np.asarray(A, dtype=float), np.asarray(B, dtype=float)
        v = np.concatenate((x, u))
        n = x.shape[0]
        J = np.empty((n, v.shape[0]))
        for j in range(v.shape[0]):
            h = self.step * max(1.0, abs(v[j]))
            up, down = v.copy(), v.copy()
            up[j] += h
            down[j] -= h
            J[:, j] = (self._f(k, up[:n], up[n:]) - self._f(k, down[:n], down[n:])) / (2 * h)
        return J[:, :n], J[:, n:]

    def learn_one(self, x: Any, u: Any, x_next: Any) -> None:
        """Linearise the plant at ``x(k+1)`` (the transition is otherwise unused).

        Invalid input, or a state at which the plant's linearisation is not finite, raises
        :class:`~efuzzy.errors.ValidationError` and leaves the oracle unchanged.
        """
        x, u = self._samples.check(x, u)
        x_next = self._samples.check_next(x, x_next)
        k = self.n_samples + 1
        u0 = np.zeros(self._samples.m)
        A, B = self._jacobians(k, x_next, u0)
        n, m = self._samples.n, self._samples.m
        a0 = self._f(k, x_next, u0) - A @ x_next
        if A.shape != (n, n) or B.shape != (n, m) or a0.shape != (n,) or not (
                np.all(np.isfinite(A)) and np.all(np.isfinite(B)) and np.all(np.isfinite(a0))):
            raise ValidationError(
                f"the plant's linearisation at x_next={x_next.tolist()} (k={k}) is not a "
                f"finite ({n}, {n}) A, ({n}, {m}) B and ({n},) a0")
        self._model = (a0, A, B)
        self.revision += 1
        self.n_samples += 1

    def rule_base(self) -> RuleBase:
        """One rule: the plant's linearisation at the current state (empty before a sample)."""
        if self._model is None:
            return no_rule(self._samples.n, self._samples.m)
        return one_rule(*self._model, self.revision)

    def state_dict(self) -> dict[str, Any]:
        """``revision``, ``n_samples`` (the time index of the current state) and, once a
        transition was seen, the linearisation ``a0`` (n,), ``A`` (n, n), ``B`` (n, m)
        (:meth:`efuzzy.learner.Learner.state_dict`). The plant is not part of it: it is
        made again from the parameters (``plant`` must then be a registry name)."""
        state: dict[str, Any] = {"revision": self.revision, "n_samples": self.n_samples}
        if self._model is not None:
            state.update(zip(("a0", "A", "B"), (a.copy() for a in self._model), strict=True))
        return state

    def load_state(self, state: Any) -> None:
        """Restore :meth:`state_dict` into this unused oracle, checked (shapes of the
        plant's dimensions, finite values, counters); on a problem it is unchanged."""
        r = StateReader(state, "PlantOracle state")
        unfitted(self, self.n_samples > 0)
        samples = r.int("n_samples")
        revision = r.int("revision", 0, samples)
        n, m = self._samples.n, self._samples.m
        model = None
        if samples:
            model = (r.array("a0", (n,)), r.array("A", (n, n)), r.array("B", (n, m)))
        r.finish()
        self._model, self.revision, self.n_samples = model, revision, samples

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict[str, Any]]:
        yield {"plant": "henon"}
        yield {"plant": "henon", "plant_params": {"alpha": 1.4, "beta": 0.3}, "step": 1e-4}
