"""``rls-affine``: one global affine state-space model updated by RLS with forgetting.

The self-tuning-regulator baseline of adaptive control (Astrom & Wittenmark): a single model
``x(k+1) = a0 + A x(k) + B u(k)`` valid everywhere, re-estimated at every sample by
recursive least squares with exponential forgetting, so that it tracks the local behaviour of
a nonlinear plant. Its rule base has one rule (:class:`~efuzzy.memberships.GlobalRule`),
always fully active, so every designer designs one certified linear gain plus offset for the
current model.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import numpy as np

from .._validation import check_range
from ..errors import ValidationError
from ..learner import Learner
from ..state import StateReader
from ..types import RuleBase
from ._common import InputModel, Samples, no_rule, one_rule, state_dimensions, unfitted
from ._rls import weighted_rls

__all__ = ["RLSAffine"]

_ONE = np.ones(1)


class RLSAffine(Learner):
    """One global affine model by recursive least squares with forgetting.

    RLS with forgetting factor ``lam`` minimises
    ``sum_k lam^(K-k) ||y(k) - theta^T phi(k)||^2`` recursively (see
    :func:`~efuzzy.learners._rls.weighted_rls` for the update, in Joseph form, and its
    windup guard), with ``phi`` and ``y`` given by ``input_model``; the initial model is zero
    (with ``input_matrix`` as the initial ``B`` when learned) and the initial covariance
    ``rls_covariance * I``.

    Parameters
    ----------
    forgetting : float in (0, 1]
        Forgetting factor ``lam`` (1 = ordinary least squares over the whole stream; the
        default 0.98 weighs roughly the last 50 samples, a common self-tuning choice).
    rls_covariance : float > 0
        Initial covariance ``delta`` (``P(0) = delta I``).
    input_model : {"known", "learned"}
        ``"known"``: a common input matrix ``input_matrix`` (``[1, 0, ..., 0]^T`` by default
        for one input, as in the paper; required for several inputs); ``"learned"``: ``B``
        is estimated with the rest of the model.
    input_matrix : (n, m) array or None
        See ``input_model``.
    """

    def __init__(
        self,
        forgetting: float = 0.98,
        rls_covariance: float = 1000.0,
        input_model: str = "known",
        input_matrix: Any = None,
    ) -> None:
        self.forgetting = check_range("forgetting", forgetting, 0.0, 1.0, low_open=True)
        self.rls_covariance = check_range("rls_covariance", rls_covariance, 0.0,
                                          low_open=True)
        self._inputs = InputModel(input_model, input_matrix)
        self.input_model = self._inputs.input_model
        self.input_matrix = self._inputs.input_matrix
        self._samples = Samples(self._inputs.states, self._inputs.inputs, self._inputs)
        self._theta: np.ndarray | None = None  # (1, p, n)
        self._P: np.ndarray | None = None  # (1, p, p)
        self._trace0 = np.zeros(1)
        self.revision = 0
        self.n_samples = 0

    @property
    def n_rules(self) -> int:
        return 0 if self._theta is None else 1

    def n_active(self, x: Any) -> int:
        """1 once a model exists (its one rule is active everywhere), else 0."""
        self._samples.check_state(x)
        return self.n_rules

    def predict_one(self, x: Any, u: Any) -> np.ndarray | None:
        """``a0 + A x + B u`` of the current model; None before the first sample."""
        x, u = self._samples.check(x, u)
        if self._theta is None:
            return None
        return self._inputs.output(self._inputs.regressor(x, u) @ self._theta[0], u)

    def learn_one(self, x: Any, u: Any, x_next: Any) -> None:
        """One RLS step on the transition ``(x(k), u(k), x(k+1))``.

        Invalid input, or a sample so large that the update would overflow, raises
        :class:`~efuzzy.errors.ValidationError` and leaves the learner unchanged.
        """
        x, u = self._samples.check(x, u)
        x_next = self._samples.check_next(x, x_next)
        first = self._theta is None
        if first:
            n, m = x.shape[0], u.shape[0]
            self._inputs.fix(n, m)
            p = self._inputs.width(n, m)
            theta = self._inputs.initial(n, m)[None]
            P = self.rls_covariance * np.eye(p)[None]
            trace0 = np.array([self.rls_covariance * p])
        else:
            theta, P, trace0 = self._theta, self._P, self._trace0
        phi = self._inputs.regressor(x, u)
        theta, P = weighted_rls(theta, P, trace0, phi, self._inputs.target(u, x_next), _ONE,
                                self.forgetting)
        if not math.isfinite(np.add.reduce(theta, None) + np.add.reduce(P, None)):
            if first:
                self._inputs.B = None
            raise ValidationError(
                f"the sample x={x.tolist()}, u={u.tolist()}, x_next={x_next.tolist()} is too "
                "large for a finite RLS update; scale the data or the prior (rls_covariance)")
        if first:
            self._samples.n, self._samples.m = x.shape[0], u.shape[0]
            self._trace0 = trace0
        self._theta, self._P = theta, P
        self.revision += 1
        self.n_samples += 1

    def rule_base(self) -> RuleBase:
        """One rule with the current model (:class:`~efuzzy.memberships.GlobalRule`)."""
        if self._theta is None:
            n = self._samples.states or 0
            return no_rule(n, self._samples.inputs or 1)
        a0, A, B = self._inputs.split(self._theta, self._samples.n)
        return one_rule(a0[0], A[0], B[0], self.revision)

    def covariance(self) -> np.ndarray | None:
        """Copy of the RLS covariance ``P`` (None before the first sample)."""
        return None if self._P is None else self._P[0].copy()

    def state_dict(self) -> dict[str, Any]:
        """``n``, ``m`` (None before the first sample), ``revision``, ``n_samples`` and,
        once fitted, the arrays ``theta`` (1, p, n), ``P`` (1, p, p) and ``trace0`` (1,)
        (:meth:`efuzzy.learner.Learner.state_dict`)."""
        state: dict[str, Any] = {"n": self._samples.n, "m": self._samples.m,
                                 "revision": self.revision, "n_samples": self.n_samples}
        if self._theta is not None:
            state.update(theta=self._theta.copy(), P=self._P.copy(), trace0=self._trace0.copy())
        return state

    def load_state(self, state: Any) -> None:
        """Restore :meth:`state_dict` into this unfitted learner, checked (dimensions,
        finite model, symmetric positive definite covariance, positive trace, counters);
        on a problem the learner is unchanged."""
        r = StateReader(state, "RLSAffine state")
        unfitted(self, self._theta is not None)
        samples = r.int("n_samples")
        revision = r.int("revision", 0, samples)
        dims = state_dimensions(r, self._samples, self._inputs, samples)
        if dims is None:
            r.finish()
            return
        n, m = dims
        p = self._inputs.width(n, m)
        theta, P = r.array("theta", (1, p, n)), r.covariances("P", (1, p, p))
        trace0 = r.array("trace0", (1,))
        if trace0[0] <= 0.0:
            raise r.fail("trace0", "must be positive")
        r.finish()
        self._inputs.fix(n, m)
        self._samples.n, self._samples.m = n, m
        self._theta, self._P, self._trace0 = theta, P, trace0
        self.revision, self.n_samples = revision, samples

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict[str, Any]]:
        yield {}
        yield {"forgetting": 1.0, "rls_covariance": 10.0}
        yield {"forgetting": 0.9, "input_model": "learned", "input_matrix": [[1.0], [0.0]]}
