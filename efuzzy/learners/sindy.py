"""``sindy``: discrete-time SINDy refit on a sliding window, linearised at the current state.

Sparse identification of nonlinear dynamics (Brunton, Proctor & Kutz 2016) in its
discrete-time form, by `pysindy <https://pysindy.readthedocs.io>`_'s ``DiscreteSINDy`` with a
``PolynomialLibrary`` of the chosen degree and the ``STLSQ`` optimiser: the identified map is
``x(k+1) = Xi Theta(v(k))`` with ``Theta`` the monomials of ``v = x`` (known input matrix,
target ``x(k+1) - B u(k)``) or of ``v = [x, u]`` (learned ``B``).

The model is refit on the last ``window`` samples: first as soon as the window holds as many
samples as the library has terms, then every ``period`` samples. Its rule base is one rule
(:class:`~efuzzy.memberships.GlobalRule`): the linearisation of the identified map at the
current state ``x_c`` (the ``x(k+1)`` of the last transition learnt), with the input at
``u = 0``::

    A = d(Xi Theta)/dx (x_c, 0),  B = d(Xi Theta)/du (x_c, 0) (or the known B),
    a0 = Xi Theta(x_c, 0) - A x_c

computed from the library's exponents in closed form. :meth:`SINDy.predict_one` evaluates that
affine model, so at ``x = x_c`` it is the identified map's one-step prediction exactly (for a
map affine in ``u``), and it always agrees with the snapshot.

pysindy is an optional dependency (``pip install "efuzzy[sindy]"``); it is imported only when
a fit runs, and constructing the learner without it raises a clear error
(:meth:`SINDy.available`).
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Iterator
from typing import Any

import numpy as np

from .._validation import check_int, check_range
from ..base import Availability
from ..errors import ConfigError, ValidationError
from ..state import StateReader
from ..types import RuleBase
from ._common import (
    InputModel,
    Linearisation,
    Samples,
    no_rule,
    one_rule,
    state_dimensions,
    unfitted,
)

__all__ = ["SINDy"]

#: Largest polynomial degree and window accepted (the library grows as C(n + d, d)).
MAX_DEGREE = 5
MAX_WINDOW = 100_000


@functools.cache
def _pysindy_problem() -> str:
    """Why pysindy cannot be used here ("" when it can)."""
    try:
        import pysindy  # noqa: F401
    except Exception as exc:  # noqa: BLE001 - any import failure makes the learner unusable
        return f"pysindy is not importable ({type(exc).__name__}: {exc})"
    return ""


def _monomials(v: np.ndarray, powers: np.ndarray) -> np.ndarray:
    """(terms,) values of the monomials ``prod_j v_j^powers[t, j]``."""
    return np.prod(v ** powers, axis=1)


def _monomial_jacobian(v: np.ndarray, powers: np.ndarray) -> np.ndarray:
    """(terms, len(v)) derivatives ``d/dv_j prod_l v_l^p_l = p_j v_j^(p_j - 1) prod_{l!=j}``."""
    out = np.zeros(powers.shape, dtype=float)
    for j in range(powers.shape[1]):
        has = powers[:, j] > 0
        lowered = powers[has].copy()
        lowered[:, j] -= 1
        out[has, j] = powers[has, j] * np.prod(v ** lowered, axis=1)
    return out


class SINDy(Linearisation):
    """Discrete-time SINDy (pysindy) on a sliding window, linearised at the current state.

    Parameters
    ----------
    degree : int in [1, 5]
        Degree of the polynomial library (with constant and interaction terms).
    threshold : float >= 0
        STLSQ sparsity threshold: coefficients below it are zeroed at each iteration.
    alpha : float >= 0
        STLSQ ridge regularisation.
    window : int in [2, 100000]
        Number of most recent transitions each fit uses.
    period : int >= 1
        Samples between refits (after the first fit; see the module docstring).
    input_model : {"known", "learned"}
        ``"known"``: a common input matrix (``[1, 0, ..., 0]^T`` by default for one input, as
        in the paper; ``input_matrix`` required for several inputs) and the library on ``x``
        only; ``"learned"``: the library on ``[x, u]``, ``B`` from its derivative.
    input_matrix : (n, m) array or None
        See ``input_model``.

    Raises
    ------
    ConfigError
        If pysindy cannot be imported (see :meth:`available`).
    """

    def __init__(
        self,
        degree: int = 2,
        threshold: float = 0.05,
        alpha: float = 0.05,
        window: int = 100,
        period: int = 25,
        input_model: str = "known",
        input_matrix: Any = None,
    ) -> None:
        self.degree = check_int("degree", degree, 1, MAX_DEGREE)
        self.threshold = check_range("threshold", threshold, 0.0)
        self.alpha = check_range("alpha", alpha, 0.0)
        self.window = check_int("window", window, 2, MAX_WINDOW)
        self.period = check_int("period", period, 1)
        self._inputs = InputModel(input_model, input_matrix)
        self.input_model = self._inputs.input_model
        self.input_matrix = self._inputs.input_matrix
        availability = self.available()
        if not availability:
            raise ConfigError(
                f"the sindy learner needs pysindy: {availability.reason}; install it "
                "with pip install 'efuzzy[sindy]'")
        self._samples = Samples(self._inputs.states, self._inputs.inputs, self._inputs)
        self._buffer: np.ndarray | None = None  # (window, n + m + n) ring of [x, u, x_next]
        self.n_samples = 0
        self.n_fits = 0
        self.fit_failures = 0
        self._fitted_at = 0
        self._coef: np.ndarray | None = None  # (n, terms)
        self._powers: np.ndarray | None = None  # (terms, n or n + m)
        self._model: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # a0, A, B
        self.revision = 0

    @classmethod
    def available(cls) -> Availability:
        """Whether pysindy can be imported here, and why not when it cannot."""
        problem = _pysindy_problem()
        return Availability(not problem, problem)

    # ------------------------------------------------------------------- fit
    def _terms(self, n: int, m: int) -> int:
        """Number of library terms: ``C(v + d, d)`` monomials of ``v`` variables."""
        v = n + (m if self._inputs.learned else 0)
        return math.comb(v + self.degree, self.degree)

    def _due(self, count: int, n: int, m: int) -> bool:
        if self._coef is None:
            return count >= min(self.window, self._terms(n, m))
        return self.n_samples + 1 - self._fitted_at >= self.period

    def _fit(self, data: np.ndarray, n: int, m: int) -> tuple[np.ndarray, np.ndarray] | None:
        """``(coefficients, powers)`` of a DiscreteSINDy fit on ``data`` rows ``[x, u, y]``,
        or None when the fit fails or is not finite."""
        import pysindy as ps

        X, U = data[:, :n], data[:, n : n + m]
        Y = self._inputs.target_rows(U, data[:, n + m :])
        library = ps.PolynomialLibrary(degree=self.degree)
        model = ps.DiscreteSINDy(optimizer=ps.STLSQ(threshold=self.threshold, alpha=self.alpha),
                                 feature_library=library)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # STLSQ's "eliminated all coefficients"
                model.fit(X, t=1, x_next=Y, u=U if self._inputs.learned else None)
            coef = np.array(model.coefficients(), dtype=float)
            powers = np.array(model.feature_library.powers_, dtype=np.int64)
        except Exception:  # noqa: BLE001 - a failed refit keeps the previous model
            return None
        if coef.shape != (n, powers.shape[0]) or not np.all(np.isfinite(coef)):
            return None
        return coef, powers

    def _linearise(self, coef: np.ndarray, powers: np.ndarray, x: np.ndarray,
                   n: int, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(a0, A, B)`` of the identified map at ``(x, u = 0)`` (module docstring)."""
        v = np.concatenate((x, np.zeros(m))) if self._inputs.learned else x
        J = coef @ _monomial_jacobian(v, powers)
        A = J[:, :n]
        B = J[:, n:] if self._inputs.learned else self._inputs.B
        return coef @ _monomials(v, powers) - A @ x, A, B

    # ------------------------------------------------------------------- API
    def learn_one(self, x: Any, u: Any, x_next: Any) -> None:
        """Store the transition, refit when due, and linearise at ``x(k+1)``.

        Invalid input, or a sample whose linearisation is not finite, raises
        :class:`~efuzzy.errors.ValidationError` and leaves the learner unchanged. A refit
        that pysindy cannot complete keeps the previous model and is counted in
        :attr:`fit_failures`.
        """
        x, u = self._samples.check(x, u)
        x_next = self._samples.check_next(x, x_next)
        n, m = x.shape[0], u.shape[0]
        first = self._buffer is None  # no fit is due yet (a library has >= 2 terms)
        buffer = np.zeros((self.window, 2 * n + m)) if first else self._buffer
        row = np.concatenate((x, u, x_next))
        count = min(self.n_samples + 1, self.window)  # samples in the window, this one too
        slot = self.n_samples % self.window
        coef, powers, fitted_at = self._coef, self._powers, self._fitted_at
        refit = self._due(count, n, m)
        if refit:  # the window in time order, ending with this sample
            past = (buffer[: self.n_samples] if self.n_samples < self.window
                    else np.concatenate((buffer[slot + 1 :], buffer[:slot])))
            fit = self._fit(np.vstack((past, row)), n, m)
            if fit is not None:
                (coef, powers), fitted_at = fit, self.n_samples + 1
        model = None if coef is None else self._linearise(coef, powers, x_next, n, m)
        if model is not None and not all(np.all(np.isfinite(a)) for a in model):
            raise ValidationError(
                f"the linearisation at x_next={x_next.tolist()} is not finite; the state is "
                "too large for the identified polynomial map")
        buffer[slot] = row
        if first:
            self._inputs.fix(n, m)
            self._buffer = buffer
            self._samples.n, self._samples.m = n, m
        if refit:
            self.n_fits += fit is not None
            self.fit_failures += fit is None
        self._coef, self._powers, self._fitted_at = coef, powers, fitted_at
        if model is not None:
            self._model = model
            self.revision += 1
        self.n_samples += 1

    def rule_base(self) -> RuleBase:
        """One rule: the linearisation at the current state (empty before the first fit)."""
        if self._model is None:
            n = self._samples.n or self._samples.states or 0
            return no_rule(n, self._samples.m or self._samples.inputs or 1)
        return one_rule(*self._model, self.revision)

    def coefficients(self) -> np.ndarray | None:
        """(n, terms) copy of the identified coefficients ``Xi`` (None before the first fit)."""
        return None if self._coef is None else self._coef.copy()

    # ------------------------------------------------------------------ saving
    def state_dict(self) -> dict[str, Any]:
        """Everything learnt (:meth:`efuzzy.learner.Learner.state_dict`): ``n``, ``m``
        (None before the first sample), ``n_samples``, ``n_fits``, ``fit_failures``,
        ``fitted_at``, ``revision``; the array ``buffer`` (window, 2n + m), the ring of
        ``[x, u, x_next]`` rows the next fits use, and after the first fit ``coef``
        (n, terms) and ``powers`` (terms, variables), the identified map. No pysindy object
        is kept between fits, so nothing is refitted when the state is loaded; the
        linearisation is computed again from ``coef`` at the last ``x_next``."""
        state: dict[str, Any] = {"n": self._samples.n, "m": self._samples.m,
                                 "n_samples": self.n_samples, "n_fits": self.n_fits,
                                 "fit_failures": self.fit_failures, "fitted_at": self._fitted_at,
                                 "revision": self.revision}
        if self._buffer is not None:
            state["buffer"] = self._buffer.copy()
        if self._coef is not None:
            state.update(coef=self._coef.copy(), powers=self._powers.copy())
        return state

    def load_state(self, state: Any) -> None:
        """Restore :meth:`state_dict` into this unfitted learner, checked: dimensions, a
        finite window of this ``window``, finite coefficients of a library of at most this
        ``degree``, counters; on a problem the learner is unchanged."""
        r = StateReader(state, "SINDy state")
        unfitted(self, self._buffer is not None)
        samples = r.int("n_samples")
        fits = r.int("n_fits", 0, samples)
        failures = r.int("fit_failures", 0, samples - fits)
        fitted_at = r.int("fitted_at", 0, samples)
        revision = r.int("revision", 0, samples)
        dims = state_dimensions(r, self._samples, self._inputs, samples)
        if dims is None:
            r.finish()
            return
        n, m = dims
        buffer = r.array("buffer", (self.window, 2 * n + m))
        coef = powers = model = None
        if fits:
            v = n + (m if self._inputs.learned else 0)
            powers = r.array("powers", (None, v), "i", low=0)
            if powers.shape[0] > self._terms(n, m) or np.any(powers.sum(axis=1) > self.degree):
                raise r.fail("powers", f"is not a polynomial library of degree <= {self.degree} "
                             f"in {v} variables")
            coef = r.array("coef", (n, powers.shape[0]))
        r.finish()
        inputs_before = self._inputs.B
        self._inputs.fix(n, m)
        if coef is not None:
            x_c = buffer[(samples - 1) % self.window, n + m :]
            model = self._linearise(coef, powers, x_c, n, m)
            if not all(np.all(np.isfinite(a)) for a in model):
                self._inputs.B = inputs_before
                raise r.fail("coef", f"gives a linearisation at x_c={x_c.tolist()} that is not "
                             "finite")
        self._buffer, self._samples.n, self._samples.m = buffer, n, m
        self._coef, self._powers, self._model = coef, powers, model
        self.n_samples, self.n_fits, self.fit_failures = samples, fits, failures
        self._fitted_at, self.revision = fitted_at, revision

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict[str, Any]]:
        # long periods: each pysindy fit costs tens of milliseconds
        yield {"period": 50}
        yield {"degree": 3, "threshold": 0.01, "window": 40, "period": 60}
        yield {"degree": 2, "input_model": "learned", "input_matrix": [[1.0], [0.0]],
               "period": 75}
