"""Conformance checks every :class:`~efuzzy.plant.Plant` must pass (River's ``check_estimator``).

:func:`plant_checks` returns ``(name, check)`` pairs; each check takes no argument, works on
clones of the given plant (which it never modifies) and raises :class:`AssertionError` with a
message saying what is wrong.
"""

from __future__ import annotations

import functools
import pickle
from collections.abc import Callable

import numpy as np

from ..plant import Plant

__all__ = ["plant_checks"]

Check = tuple[str, Callable[[], None]]

#: Length of the trajectories the checks compare.
STEPS = 12


def _inputs(plant: Plant, steps: int = STEPS) -> np.ndarray:
    """A small deterministic input sequence (zero first, then a gentle excitation)."""
    k = np.arange(steps)[:, None]
    j = np.arange(plant.n_inputs)[None, :]
    u = 0.01 * np.sin(0.7 * k + j)
    u[0] = 0.0
    return u


def _trajectory(plant: Plant, steps: int = STEPS) -> np.ndarray:
    x = plant.x0
    out = [x]
    for k, u in enumerate(_inputs(plant, steps)):
        x = plant.step(k, x, u)
        out.append(x)
    return np.array(out)


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and np.array_equal(a, b, equal_nan=True)


def check_dimensions(plant: Plant) -> None:
    """``n_states``/``n_inputs`` are positive ints; ``x0`` and ``equilibrium`` are (n,) finite."""
    for attr in ("n_states", "n_inputs"):
        value = getattr(plant, attr, None)
        assert isinstance(value, (int, np.integer)) and not isinstance(value, bool) and (
            value >= 1
        ), f"{type(plant).__name__}.{attr} must be a positive int, got {value!r}"
    n = plant.n_states
    for attr in ("x0", "equilibrium"):
        value = np.asarray(getattr(plant, attr))
        assert value.shape == (n,), (
            f"{type(plant).__name__}.{attr} must have shape ({n},), got {value.shape}"
        )
        assert np.all(np.isfinite(value)), f"{type(plant).__name__}.{attr} is not finite"


def check_step_shape(plant: Plant) -> None:
    """``step`` returns a new finite float array of shape (n,)."""
    plant = plant.clone()
    x, u = plant.x0, np.zeros(plant.n_inputs)
    out = plant.step(0, x, u)
    assert isinstance(out, np.ndarray), (
        f"step must return a numpy array, got {type(out).__name__}"
    )
    assert out.shape == (plant.n_states,), (
        f"step must return shape ({plant.n_states},), got {out.shape}"
    )
    assert out.dtype.kind == "f", f"step must return floats, got dtype {out.dtype}"
    assert np.all(np.isfinite(out)), f"step from x0 with u=0 is not finite: {out}"
    assert not np.shares_memory(out, x), "step must return a new array, not its input x"


def check_deterministic(plant: Plant) -> None:
    """The same ``(k, x, u)`` always gives the same next state; two clones agree bit for bit."""
    a, b = _trajectory(plant.clone()), _trajectory(plant.clone())
    assert _same(a, b), "two clones of the plant produced different trajectories"
    p = plant.clone()
    x, u = p.x0, _inputs(p)[1]
    assert _same(p.step(3, x, u), p.step(3, x, u)), "step(k, x, u) is not repeatable"


def check_no_input_mutation(plant: Plant) -> None:
    """``step`` does not write into its state or input arguments."""
    p = plant.clone()
    x, u = p.x0, _inputs(p)[1]
    x_copy, u_copy = x.copy(), u.copy()
    x.setflags(write=False)
    u.setflags(write=False)
    try:
        p.step(0, x, u)
    except ValueError as exc:
        raise AssertionError(f"step tried to modify its arguments in place: {exc}") from exc
    assert _same(x, x_copy) and _same(u, u_copy), "step modified its arguments"


def check_x0_is_a_copy(plant: Plant) -> None:
    """Changing the array returned by ``x0`` does not change the plant."""
    p = plant.clone()
    before = np.array(p.x0, copy=True)
    x0 = p.x0
    if x0.flags.writeable:
        x0 += 1.0
    assert _same(np.asarray(p.x0), before), "x0 returns a view of the plant's own state"


def check_clone(plant: Plant) -> None:
    """``clone`` gives a new instance of the same type and parameters that behaves the same."""
    twin = plant.clone()
    assert type(twin) is type(plant) and twin is not plant, "clone must return a new instance"
    assert sorted(twin.get_params()) == sorted(plant.get_params()), (
        "clone changed the parameter names"
    )
    assert _same(_trajectory(twin), _trajectory(plant.clone())), (
        "a clone does not reproduce the plant's trajectory"
    )
    rebuilt = type(plant)(**plant.get_params())
    assert _same(_trajectory(rebuilt), _trajectory(plant.clone())), (
        "type(plant)(**plant.get_params()) does not reproduce the plant"
    )


def check_pickle(plant: Plant) -> None:
    """A pickled plant, restored, continues the trajectory bit for bit."""
    p = plant.clone()
    try:
        restored = pickle.loads(pickle.dumps(p))
    except Exception as exc:  # noqa: BLE001 - report any pickling failure as a check failure
        raise AssertionError(f"plant cannot be pickled: {type(exc).__name__}: {exc}") from exc
    assert _same(_trajectory(restored), _trajectory(p)), (
        "the unpickled plant behaves differently"
    )


def check_repr(plant: Plant) -> None:
    """``repr`` works and names the class."""
    text = repr(plant)
    assert type(plant).__name__ in text, f"repr does not name the class: {text!r}"


_CHECKS = (
    check_dimensions, check_step_shape, check_deterministic, check_no_input_mutation,
    check_x0_is_a_copy, check_clone, check_pickle, check_repr,
)


def plant_checks(plant: Plant) -> list[Check]:
    """Every conformance check for ``plant``, as ``(name, zero-argument callable)`` pairs."""
    if not isinstance(plant, Plant):
        raise TypeError(f"plant_checks needs a Plant instance, got {type(plant).__name__}")
    return [(check.__name__, functools.partial(check, plant)) for check in _CHECKS]
