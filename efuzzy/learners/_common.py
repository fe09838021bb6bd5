"""Plumbing shared by the learners: the input model, sample checks, one-rule snapshots.

The input model says how a learner treats ``u``. ``"known"``: one input matrix ``B`` common
to every rule (the paper's ``B = [1, 0, ..., 0]^T`` by default for one input) and the model
regresses ``x(k+1) - B u(k)`` on ``phi = [1, x(k)]``; ``"learned"``: it regresses ``x(k+1)``
on ``phi = [1, x(k), u(k)]`` and learns ``B^i``. With more than one input and no
``input_matrix``, ``"known"`` has no ``B`` to assume: :func:`require_input_matrix` refuses it
rather than drive the plant through its first input only.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._validation import all_finite, as_matrix, as_vector, check_choice
from ..errors import StateError, ValidationError
from ..learner import Learner
from ..memberships import GlobalRule
from ..state import StateReader
from ..types import RuleBase

__all__ = ["INPUT_MODELS", "InputModel", "Samples", "Linearisation", "require_input_matrix",
           "vector",
           "one_rule", "no_rule", "state_dimensions", "unfitted"]

INPUT_MODELS = ("known", "learned")
_ONE = np.ones(1)
_ONE.setflags(write=False)


def vector(name: str, value: Any, size: int | None) -> np.ndarray:
    """``value`` as a finite float vector of length ``size`` (any if None), fast when it
    already is one."""
    if (
        type(value) is np.ndarray
        and value.dtype == np.float64
        and value.shape == (size,)
        and all_finite(value)
    ):
        return value
    return as_vector(name, value, size)


def require_input_matrix(m: int, input_matrix: np.ndarray | None, input_model: str) -> None:
    """Refuse ``m > 1`` inputs with no ``input_matrix`` unless ``input_model="learned"``
    (``"known"``, and SS-FBeM's ``"adaptive"`` until a change is detected, use ``B``).

    Raises
    ------
    ValidationError
        Naming ``u``, ``input_matrix`` and ``input_model``.
    """
    if m > 1 and input_matrix is None and input_model != "learned":
        raise ValidationError(
            f"u has {m} entries but no input_matrix was given: with input_model="
            f"{input_model!r} the "
            f"learner needs the (n, {m}) input matrix B (pass input_matrix=...), or "
            f"input_model='learned' to learn B^i from the data; it does not assume that "
            f"only the first input acts")


def one_rule(a0: np.ndarray, A: np.ndarray, B: np.ndarray, revision: int) -> RuleBase:
    """A one-rule snapshot of the global model ``x(k+1) = a0 + A x(k) + B u(k)``."""
    return RuleBase(a0[None], A[None], B[None], np.array([revision], np.int64), GlobalRule())


def no_rule(n: int, m: int) -> RuleBase:
    """The empty snapshot of a one-rule learner that has no model yet."""
    return RuleBase(np.zeros((0, n)), np.zeros((0, n, n)), np.zeros((0, n, m)),
                    np.zeros(0, np.int64), GlobalRule(0))


class InputModel:
    """The ``input_model`` / ``input_matrix`` pair of a learner, validated.

    Parameters
    ----------
    input_model : {"known", "learned"} (module docstring).
    input_matrix : (n, m) array or None
        ``"known"``: the common ``B`` (default ``e1`` for one input; required for several).
        ``"learned"``: the initial guess of a new model's ``B^i`` (zero without it).
    """

    def __init__(self, input_model: str, input_matrix: Any) -> None:
        self.input_model = check_choice("input_model", input_model, INPUT_MODELS)
        self.input_matrix = None if input_matrix is None else as_matrix(
            "input_matrix", input_matrix, (None, None))
        if self.input_matrix is not None and 0 in self.input_matrix.shape:
            raise ValidationError(
                f"input_matrix must have at least one row and one column, got shape "
                f"{self.input_matrix.shape}")
        self.B: np.ndarray | None = None  # the known B, once the dimensions are fixed

    @property
    def learned(self) -> bool:
        return self.input_model == "learned"

    @property
    def states(self) -> int | None:
        """State dimension fixed by ``input_matrix``, if given."""
        return None if self.input_matrix is None else self.input_matrix.shape[0]

    @property
    def inputs(self) -> int | None:
        """Input dimension fixed by ``input_matrix``, if given."""
        return None if self.input_matrix is None else self.input_matrix.shape[1]

    def fix(self, n: int, m: int) -> None:
        """Fix the dimensions from the first sample (its ``u`` checked by :meth:`check`)."""
        if self.input_matrix is not None:
            self.B = self.input_matrix.copy()
        else:
            self.B = np.zeros((n, m))
            self.B[0, 0] = 1.0

    def check(self, u: np.ndarray) -> None:
        """Refuse a first ``u`` that ``"known"`` has no input matrix for."""
        require_input_matrix(u.shape[0], self.input_matrix, self.input_model)

    def width(self, n: int, m: int) -> int:
        """Length ``p`` of the regressor."""
        return 1 + n + (m if self.learned else 0)

    def regressor(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``phi = [1, x]`` (known ``B``) or ``[1, x, u]`` (learned)."""
        return np.concatenate((_ONE, x, u) if self.learned else (_ONE, x))

    def target(self, u: np.ndarray, x_next: np.ndarray) -> np.ndarray:
        """What the model regresses: ``x(k+1) - B u(k)`` (known ``B``) or ``x(k+1)``."""
        return x_next if self.learned else x_next - self.B @ u

    def target_rows(self, U: np.ndarray, X_next: np.ndarray) -> np.ndarray:
        """:meth:`target` of every row of ``U`` (K, m) and ``X_next`` (K, n)."""
        return X_next if self.learned else X_next - U @ self.B.T

    def output(self, y: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The estimate of ``x(k+1)`` from a model output ``y = theta^T phi``."""
        return y if self.learned else y + self.B @ u

    def initial(self, n: int, m: int) -> np.ndarray:
        """(p, n) initial model: zero, with ``input_matrix^T`` as the ``B`` rows if learned."""
        theta = np.zeros((self.width(n, m), n))
        if self.learned and self.input_matrix is not None:
            theta[1 + n :] = self.input_matrix.T
        return theta

    def split(self, theta: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(a0, A, B)`` of (r, p, n) models: (r, n), (r, n, n), (r, n, m)."""
        a0 = theta[:, 0, :]
        A = theta[:, 1 : 1 + n, :].transpose(0, 2, 1)
        if self.learned:
            B = theta[:, 1 + n :, :].transpose(0, 2, 1)
        else:
            B = np.repeat(self.B[None], theta.shape[0], axis=0)
        return a0, A, B


class Samples:
    """Validation of the samples of a learner whose dimensions the first sample fixes.

    ``states`` / ``inputs`` are the dimensions the parameters fix before any sample (None if
    free, ``states_from`` names the parameter that fixes ``states``); :meth:`check`
    validates ``x`` and ``u`` (naming them) and, until the dimensions are fixed, refuses an
    input the learner's ``inputs_model`` has no input matrix for; :meth:`check_next`
    validates ``x_next``.
    """

    def __init__(self, states: int | None, inputs: int | None,
                 inputs_model: InputModel | None = None,
                 states_from: str = "input_matrix") -> None:
        self.states, self.inputs, self.states_from = states, inputs, states_from
        self.inputs_model = inputs_model
        self.n: int | None = None
        self.m: int | None = None

    def check(self, x: Any, u: Any) -> tuple[np.ndarray, np.ndarray]:
        """Validated ``(x, u)``; raises :class:`ValidationError` before anything changes."""
        x = self.check_state(x)
        if self.m is not None:
            return x, vector("u", u, self.m)
        u = vector("u", u, self.inputs)
        if self.inputs_model is not None:
            self.inputs_model.check(u)
        return x, u

    def check_state(self, x: Any) -> np.ndarray:
        """Validated ``x`` alone (for queries that take no input)."""
        x = vector("x", x, self.n)
        if self.n is None and self.states is not None and x.shape[0] != self.states:
            raise ValidationError(
                f"x must have length {self.states} (the rows of {self.states_from}), got "
                f"length {x.shape[0]}")
        return x

    def check_next(self, x: np.ndarray, x_next: Any) -> np.ndarray:
        return vector("x_next", x_next, x.shape[0])


def state_dimensions(reader: StateReader, samples: Samples, inputs: InputModel | None,
                     learnt: int) -> tuple[int, int] | None:
    """The ``n``, ``m`` entries of a learner state, checked against the dimensions the
    parameters fix (``samples``, ``inputs``); None when the state has none yet, which only a
    learner that has learnt nothing (``learnt == 0``) may have."""
    n, m = reader.int("n", 1, optional=True), reader.int("m", 1, optional=True)
    if n is None or m is None:
        if (n, m, learnt) != (None, None, 0):
            raise StateError(f"{reader.subject}: n and m are fixed by the first sample; got "
                             f"n={n}, m={m} after {learnt} samples")
        return None
    if learnt == 0:
        raise StateError(f"{reader.subject}: n={n} and m={m} are given, but only a first sample "
                         "fixes them and n_samples is 0")
    for key, value, fixed in (("n", n, samples.states), ("m", m, samples.inputs)):
        if fixed is not None and value != fixed:
            raise reader.fail(key, f"is {value}, but the parameters fix {fixed} "
                              f"({samples.states_from if key == 'n' else 'input_matrix'})")
    if inputs is not None:
        try:
            inputs.check(np.zeros(m))
        except ValidationError as exc:
            raise reader.fail("m", f"is not possible with these parameters: {exc}") from None
    return n, m


def unfitted(learner: Any, fitted: bool) -> None:
    """Refuse :meth:`load_state` on a learner that has learnt already."""
    if fitted:
        raise StateError(f"{type(learner).__name__}.load_state needs an unfitted learner; this "
                         f"one has learnt {learner.n_samples} samples (use a fresh instance)")


class Linearisation(Learner):
    """A learner whose one rule is an affine model ``(a0, A, B)`` in ``self._model``, valid
    everywhere (None before the first model), with samples checked by ``self._samples``
    (a :class:`Samples`): the linearisation learners ``oracle`` and ``sindy``."""

    _model: tuple[np.ndarray, np.ndarray, np.ndarray] | None
    _samples: Samples

    @property
    def n_rules(self) -> int:
        return 0 if self._model is None else 1

    def n_active(self, x: Any) -> int:
        """1 once a model exists (its one rule is active everywhere), else 0."""
        self._samples.check_state(x)
        return self.n_rules

    def predict_one(self, x: Any, u: Any) -> np.ndarray | None:
        """``a0 + A x + B u`` of the current linearisation; None before the first model."""
        x, u = self._samples.check(x, u)
        if self._model is None:
            return None
        a0, A, B = self._model
        return a0 + A @ x + B @ u
