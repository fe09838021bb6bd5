"""SS-FBeM: State-Space Fuzzy-set-Based evolving Modelling (section 2 of the paper).

Rules ``R^i: IF x is M^i THEN x^i(k+1) = a0^i + A^i x(k) + B^i u(k)`` with trapezoidal
granules ``M^i``, built from scratch from a data stream. The granule algorithm is the paper's
(expansion region eq. (exp), similarity eq. (sss), a point granule created when no expansion
region holds ``x(k)``, otherwise the support of the most similar expandable granule ``i*``
stretched to ``x(k)`` and its core moved to the midpoint). Every per-sample operation is
vectorised over rules (no Python loop over rules); rule storage grows geometrically.

The paper leaves the consequent learning open (initial model and covariance, which rules RLS
updates) and its text trains only ``i*`` while eq. (outest) blends all active rules. Each
choice is a parameter; ``docs/notes/learner.md`` records the defaults, the alternatives and
their measured Table 1 figures (``python -m benchmarks.learner_options``).

Abrupt changes of a time-varying plant (``change_detection``, :mod:`efuzzy.change`): a
sequential test on each trained rule's a-priori residual; a detection re-opens the covariance
of every rule learning from that sample, and with ``input_model="adaptive"`` (default) lets
those rules learn their input matrix from then on (``docs/notes/change-detection.md``).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import numpy as np

from .. import granules
from .._validation import as_matrix, check_choice, check_range
from ..change import CHANGE_DETECTORS, ChangeEvent, make_detector
from ..errors import StateError, ValidationError
from ..learner import Learner
from ..memberships import BoxGranules
from ..state import StateReader
from ..types import RuleBase
from ._common import require_input_matrix, vector

__all__ = ["SSFBeM"]

COORDINATES = ("raw", "minmax")
RLS_UPDATES = ("winner", "active", "global")
ESTIMATES = ("winner", "blend")
INIT_MODELS = ("inherit", "zero", "paper")
INIT_COVARIANCES = ("inherit", "prior")
RLS_PRIORS = ("local", "isotropic")
INPUT_MODELS = ("known", "learned", "adaptive")
_ONE = np.ones(1)
_ONE.setflags(write=False)
#: What :meth:`SSFBeM._evaluate` returns: similarities, active rules, their raw and normalised
#: activations, the winner (-1 if none).
_Evaluation = tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None, int]


class SSFBeM(Learner):
    """Evolving fuzzy state-space learner of the paper, section 2.

    Parameters
    ----------
    rho : float in (0, 1)
        Maximum granule width, eq. (exp), in granulation coordinates; with
        ``rls_prior="local"`` it must also keep ``rls_covariance / (rho * scale)^2`` finite
        (``rho`` above about 7.5e-154 for the defaults).
    input_matrix : (n, m) array or None
        Known input matrix ``B`` common to all rules (default ``[1, 0, ..., 0]^T`` for one
        input, as in the paper; required with ``input_model="known"`` or ``"adaptive"`` for
        more than one input, which is refused rather than driven through its first input
        only). With
        ``input_model="learned"`` it is the initial guess of a new rule's
        ``B^i`` (which inherits its neighbour's otherwise); without it that guess is zero.
    input_model : {"known", "learned", "adaptive"}
        ``"known"``: regress ``x(k+1) - B u(k)`` on ``phi = [1, x(k)]``; ``"learned"``:
        regress ``x(k+1)`` on ``phi = [1, x(k), u(k)]`` so each rule learns its own ``B^i``;
        ``"adaptive"``: ``"known"`` until the first change detected on a sample with
        ``u(k) != 0`` (``change_detection``; where u = 0 the data say nothing about ``B``),
        ``"learned"`` from then on, every existing rule starting from the known ``B`` -- held
        exactly (zero covariance) until a detection re-opens the rule, whose ``B^i`` then
        learns with the rest of its model; a rule created later starts from its neighbour's
        model (or the known ``B``) with the full prior. Without a detection it is
        ``"known"``, bit for bit.
    coordinates : {"raw", "minmax"}
        Granulate raw states, or states min-max scaled to [0, 1] with ``bounds``.
    bounds : (n, 2) array or None
        Per-dimension [min, max] for ``coordinates="minmax"``.
    estimate : {"winner", "blend"}
        A-priori one-step estimate. ``"blend"`` is eq. (outest), ``sum_i mu^ir x^i(k+1)``;
        ``"winner"`` is the local estimate of the rule ``i*`` the paper trains (the most
        similar active rule). With no active rule both use the most similar rule.
    rls_update : {"winner", "active", "global"}
        Which rules recursive least squares updates: ``"winner"`` only ``i*`` (the paper's
        text); ``"active"`` every active rule on its own error, weighted by ``mu^ir``
        (local learning); ``"global"`` every active rule on the error of the blended
        estimate eq. (outest), with regressor ``mu^ir phi`` (the rule-wise, block-diagonal
        approximation of least squares on the blended model).
    init_model : {"inherit", "zero", "paper"}
        Local model of a new rule before its first RLS step: copy of the most similar rule's
        model; zero; or the paper's ``a0_psi = x_psi(k+1) / x_psi(k)`` with ``A = 0`` (with
        ``a0_psi = x_psi(k+1)`` where ``x_psi(k) = 0``, where the paper divides by zero).
        The first rule starts from zero under ``"inherit"``.
    init_covariance : {"inherit", "prior"}
        Initial RLS covariance of a new rule: the most similar rule's covariance plus the
        prior covariance (the neighbour's posterior, broadened; requires
        ``init_model="inherit"``), or the prior covariance alone.
    rls_prior : {"local", "isotropic"}
        Shape of the prior covariance ``P0``. ``"isotropic"``: ``rls_covariance * I`` on
        ``phi``. ``"local"``: ``rls_covariance * I`` on the new rule's own coordinates
        ``[1, (x - x_c) / h, u - u_c]``, centred at its creation point ``(x_c, u_c)`` with
        ``h = rho * scale`` the largest granule width in state units, i.e.
        ``P0 = rls_covariance * M^T M`` with ``phi_local = M phi``.
    rls_covariance : float > 0
        Scale of the prior covariance.
    forgetting : float in (0, 1]
        RLS forgetting factor (1 = no forgetting). A rule's covariance is divided by the
        factor only while its trace stays below the trace of its initial covariance, so a
        rule that sees unexciting data (e.g. a regulated state) cannot wind up.
    change_detection : {"off", "cusum", "page-hinkley", "adwin", "kswin"}
        Sequential test on the a-priori residuals of the rules RLS updates
        (:mod:`efuzzy.change`). When it fires for one of them, every rule learning from that
        sample re-opens its model before the RLS step: its covariance gets the prior of a
        rule created at the sample, ``P += P0(x(k), u(k))`` (a random-walk step at the point
        where the change shows), and its test restarts. The detections are
        :attr:`changes` (of the last sample) and :attr:`n_changes` (all).
    """

    def __init__(
        self,
        rho: float = 0.3,
        input_matrix: Any = None,
        input_model: str = "adaptive",
        coordinates: str = "raw",
        bounds: Any = None,
        estimate: str = "winner",
        rls_update: str = "winner",
        init_model: str = "inherit",
        init_covariance: str = "inherit",
        rls_prior: str = "local",
        rls_covariance: float = 100.0,
        forgetting: float = 1.0,
        change_detection: str = "cusum",
    ) -> None:
        self.rho = check_range("rho", rho, 0.0, 1.0, low_open=True, high_open=True)
        self.input_model = check_choice("input_model", input_model, INPUT_MODELS)
        self.coordinates = check_choice("coordinates", coordinates, COORDINATES)
        self.estimate = check_choice("estimate", estimate, ESTIMATES)
        self.rls_update = check_choice("rls_update", rls_update, RLS_UPDATES)
        self.init_model = check_choice("init_model", init_model, INIT_MODELS)
        self.init_covariance = check_choice(
            "init_covariance", init_covariance, INIT_COVARIANCES
        )
        if self.init_covariance == "inherit" and self.init_model != "inherit":
            raise ValidationError(
                f"init_covariance='inherit' needs init_model='inherit' (the covariance "
                f"belongs to the inherited model), got init_model={init_model!r}; use "
                f"init_covariance='prior'"
            )
        self.rls_prior = check_choice("rls_prior", rls_prior, RLS_PRIORS)
        self.rls_covariance = check_range("rls_covariance", rls_covariance, 0.0, low_open=True)
        self.forgetting = check_range("forgetting", forgetting, 0.0, 1.0, low_open=True)
        self.change_detection = check_choice(
            "change_detection", change_detection, CHANGE_DETECTORS
        )
        self.input_matrix = None if input_matrix is None else as_matrix(
            "input_matrix", input_matrix, (None, None)
        )
        if self.input_matrix is not None and 0 in self.input_matrix.shape:
            raise ValidationError(
                f"input_matrix must have at least one row and one column, got shape "
                f"{self.input_matrix.shape}"
            )
        if self.coordinates == "minmax" and bounds is None:
            raise ValidationError(
                "bounds must be given as an (n, 2) array of [min, max] per state when "
                "coordinates='minmax'"
            )
        self.bounds = None if bounds is None else as_matrix("bounds", bounds, (None, 2))
        if self.bounds is not None and np.any(self.bounds[:, 1] <= self.bounds[:, 0]):
            raise ValidationError(
                f"bounds must have max > min in every row, got {self.bounds.tolist()}"
            )
        if (
            self.bounds is not None
            and self.input_matrix is not None
            and self.bounds.shape[0] != self.input_matrix.shape[0]
        ):
            raise ValidationError(
                f"bounds has {self.bounds.shape[0]} rows but input_matrix has "
                f"{self.input_matrix.shape[0]}; both must have one row per state"
            )
        self._check_prior_scale()
        self._n: int | None = None
        self._m: int | None = None
        self._c = 0
        self.n_created = 0
        self.n_samples = 0
        self.n_changes = 0
        self._changes: tuple[ChangeEvent, ...] = ()
        self._detector = make_detector(self.change_detection)
        self._memo: tuple[bytes, _Evaluation] | None = None

    def _check_prior_scale(self) -> None:
        """Refuse a ``rho`` so small that the local prior is not finite.

        ``rls_prior="local"`` scales the prior by ``1 / h`` with ``h = rho * scale``, the
        largest granule width in state units: ``P0`` has entries
        ``rls_covariance / h^2``, which must be finite, i.e. ``rho`` must exceed
        ``sqrt(rls_covariance / float_max) / min(scale)`` (about 7.5e-154 for the defaults).
        """
        if self.rls_prior != "local":
            return
        scale = (float(np.min(self.bounds[:, 1] - self.bounds[:, 0]))
                 if self.coordinates == "minmax" else 1.0)
        floor = math.sqrt(self.rls_covariance / np.finfo(float).max) / scale
        h = self.rho * scale
        if not (h > 0.0 and math.isfinite(self.rls_covariance / h / h)):
            raise ValidationError(
                f"rho = {self.rho!r} is too small for the local RLS prior: "
                f"rls_covariance / (rho * scale)^2 overflows; rho must exceed {floor:.3g} "
                f"(with rls_covariance = {self.rls_covariance:g}), or use "
                f"rls_prior='isotropic'")

    def __getstate__(self) -> dict[str, Any]:
        """Pickle without the evaluation memo of :meth:`_evaluate` (derived data)."""
        state = self.__dict__.copy()
        state["_memo"] = None
        return state

    # ------------------------------------------------------------------ state
    def _allocate(self, n: int, m: int) -> None:
        """Fix the dimensions from the first sample (validated by :meth:`_check`)."""
        self._n, self._m = n, m
        self._B = self._known_input_matrix(n, m)
        if self.coordinates == "minmax":
            self._offset = self.bounds[:, 0].copy()
            self._scale = self.bounds[:, 1] - self.bounds[:, 0]
        else:
            self._offset, self._scale = np.zeros(n), np.ones(n)
        self._learn_input = self.input_model == "learned"
        self._p = 1 + n + (m if self._learn_input else 0)
        cap = 16
        self._lower = np.zeros((cap, n))
        self._upper = np.zeros((cap, n))
        self._theta = np.zeros((cap, self._p, n))  # x(k+1) - B u ~ theta^T phi
        self._P = np.zeros((cap, self._p, self._p))
        self._trace0 = np.zeros(cap)  # trace of each rule's initial covariance (windup cap)
        self._rev = np.zeros(cap, dtype=np.int64)
        # the change detector's per-rule statistics (efuzzy.change): reference-level samples
        # and sum of squared residuals, and the test statistic (CUSUM g)
        self._ref_count = np.zeros(cap, dtype=np.int64)
        self._ref_sumsq = np.zeros(cap)
        self._change_stat = np.zeros(cap)

    def _known_input_matrix(self, n: int, m: int) -> np.ndarray:
        """The known ``B``: ``input_matrix``, or ``[1, 0, ..., 0]^T`` as in the paper."""
        if self.input_matrix is not None:
            return self.input_matrix.copy()
        B = np.zeros((n, m))
        B[0, 0] = 1.0
        return B

    def _grow(self) -> None:
        cap = 2 * self._lower.shape[0]
        for name in ("_lower", "_upper", "_theta", "_P", "_trace0", "_rev", "_ref_count",
                     "_ref_sumsq", "_change_stat"):
            old = getattr(self, name)
            new = np.zeros((cap,) + old.shape[1:], dtype=old.dtype)
            new[: self._c] = old[: self._c]
            setattr(self, name, new)

    # ------------------------------------------------------------ validation
    def _check(self, x: Any, u: Any) -> tuple[np.ndarray, np.ndarray]:
        """Validate a state and an input; raises before any state is touched."""
        n = self._n
        x = vector("x", x, n)
        if n is None:
            n_expected = self._declared_states()
            if n_expected is not None and x.shape[0] != n_expected:
                source = "input_matrix" if self.input_matrix is not None else "bounds"
                raise ValidationError(
                    f"x must have length {n_expected} (the rows of {source}), got length "
                    f"{x.shape[0]}"
                )
            m = None if self.input_matrix is None else self.input_matrix.shape[1]
            u = vector("u", u, m)
            require_input_matrix(u.shape[0], self.input_matrix, self.input_model)
            return x, u
        return x, vector("u", u, self._m)

    def _declared_states(self) -> int | None:
        """State dimension fixed by the parameters before any sample, if any."""
        if self.input_matrix is not None:
            return self.input_matrix.shape[0]
        return None if self.bounds is None else self.bounds.shape[0]

    # --------------------------------------------------------------- helpers
    def _regressor(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        if self._learn_input:
            return np.concatenate((_ONE, x, u))
        return np.concatenate((_ONE, x))

    def _target(self, u: np.ndarray, x_next: np.ndarray) -> np.ndarray:
        return x_next if self._learn_input else x_next - self._B @ u

    def _granulate(self, x: np.ndarray) -> np.ndarray:
        return x if self.coordinates == "raw" else (x - self._offset) / self._scale

    def _evaluate(self, z: np.ndarray) -> _Evaluation:
        """Evaluation of ``z`` on the granules: ``(s, idx, mu, w, winner)``.

        ``s`` (c,) similarities, eq. (sss); ``idx`` the rules whose expansion region holds
        ``z``, eq. (exp), in increasing order; ``mu = s[idx]`` and ``w`` their normalised
        activations, eq. (boundc); ``winner`` the most similar of them (``i*``, the first on a
        tie), or -1 when no rule is active (then ``mu`` and ``w`` are None).

        Memoised for the last point until the granules change: in a stream (and in the
        closed loop) ``predict_one(x(k))`` and the next ``learn_one(x(k), ...)`` evaluate the
        same point on the same granules. The arrays returned are read-only.
        """
        key = z.tobytes()
        memo = self._memo
        if memo is not None and memo[0] == key:
            return memo[1]
        c = self._c
        s, inside = granules.evaluate(z, self._lower[:c], self._upper[:c], self.rho)
        s.setflags(write=False)
        idx = inside.nonzero()[0]
        idx.setflags(write=False)
        if idx.size:
            mu = s.take(idx)
            mu.setflags(write=False)
            w = mu / np.add.reduce(mu)
            w.setflags(write=False)
            evaluation = (s, idx, mu, w, int(idx[mu.argmax()]))
        else:
            evaluation = (s, idx, None, None, -1)
        self._memo = (key, evaluation)
        return evaluation

    # ------------------------------------------------------------------- API
    @property
    def n_rules(self) -> int:
        return self._c

    def predict_one(self, x: Any, u: Any) -> np.ndarray | None:
        """A-priori one-step estimate ``x~(k+1)`` (``estimate``), eq. (outest).

        When no rule is active at ``x`` the most similar rule's model is used (the state lies
        in unexplored space, where the paper would create a rule with no model yet); None if
        the learner has no rule.
        """
        x, u = self._check(x, u)
        if self._c == 0:
            return None
        s, idx, _, w, winner = self._evaluate(self._granulate(x))
        phi = self._regressor(x, u)
        if winner < 0:
            y = phi @ self._theta[int(s.argmax())]
        elif self.estimate == "blend":
            y = w @ (phi @ self._theta.take(idx, 0))
        else:
            y = phi @ self._theta[winner]
        return y if self._learn_input else y + self._B @ u

    def n_active(self, x: Any) -> int:
        """Number of rules active at ``x`` (``mu^ir > 0``), ``rule_base().active(x).size``.

        Without a snapshot and, right after :meth:`predict_one` at the same ``x``, without a
        second evaluation of the granules (the closed loop records it at every step).
        """
        x = vector("x", x, self._n)
        if self._c == 0:
            return 0
        mu = self._evaluate(self._granulate(x))[2]
        return 0 if mu is None else int(np.count_nonzero(mu > 0.0))

    def learn_one(self, x: Any, u: Any, x_next: Any) -> None:
        """Structural and parametric update from the transition ``(x(k), u(k), x(k+1))``.

        1. Similarity and expansion regions of ``x(k)``, eqs. (sss), (exp).
        2. No active rule: create a point granule at ``x(k)`` and initialise its model
           (``init_model``, ``init_covariance``, ``rls_prior``). Otherwise stretch the support
           of the most similar expandable granule ``i*`` to include ``x(k)``; the core is the
           midpoint of the support.
        3. One RLS step (``rls_update``) on ``i*`` or on the active rules.

        Everything is computed before anything is stored: invalid input -- including a
        sample so large that the update would overflow -- raises
        :class:`~efuzzy.errors.ValidationError` and leaves the learner unchanged.
        """
        x, u = self._check(x, u)
        x_next = vector("x_next", x_next, x.shape[0])
        before = None
        if self._n is None:
            before = dict(self.__dict__)
            self._allocate(x.shape[0], u.shape[0])
        z = self._granulate(x)
        phi = self._regressor(x, u)
        target = self._target(u, x_next)
        s, idx, _, w, winner = self._evaluate(z) if self._c else (None, None, None, None, -1)
        active = winner >= 0
        if not active:
            theta, P = self._initial(x, u, target, s)
            w, shared, trace0 = _ONE, False, np.trace(P, axis1=1, axis2=2)
        else:
            shared = self.rls_update == "global"
            if self.rls_update == "winner":
                idx, w = slice(winner, winner + 1), _ONE
                theta, P, trace0 = self._theta[idx], self._P[idx], self._trace0[idx]
            else:  # take: the same rows as fancy indexing, at a third of its cost
                theta, P = self._theta.take(idx, 0), self._P.take(idx, 0)
                trace0 = self._trace0.take(idx)
        outcome, widen, pred = None, False, None
        if active and self._detector is not None:
            rules = idx if shared or self.rls_update == "active" else np.array([winner])
            pred = phi @ theta
            residual = target - pred
            if self.coordinates == "minmax":
                residual /= self._scale
            outcome = self._detector.test(rules, residual, self._ref_count, self._ref_sumsq,
                                          self._change_stat)
            if outcome.any:  # re-open every rule learning from this sample
                # B can only have shown a change in data where the input acts
                widen = (self.input_model == "adaptive" and not self._learn_input
                         and bool(np.any(u != 0.0)))
                if widen:  # from now on B^i is a parameter, starting at the known B
                    theta, P = _with_input_block(theta, P, self._B)
                    phi, target, pred = np.concatenate((_ONE, x, u)), x_next, None
                P = P + self._prior(x, u, P.shape[-1])
        theta, P = self._rls(theta, P, trace0, phi, target, w, shared, pred)
        if not math.isfinite(np.add.reduce(theta, None) + np.add.reduce(P, None)):
            if before is not None:
                self.__dict__.clear()
                self.__dict__.update(before)
            raise ValidationError(
                f"the sample x={x.tolist()}, u={u.tolist()}, x_next={x_next.tolist()} is too "
                "large for a finite RLS update; scale the data or the prior (rls_covariance)"
            )
        if widen:
            self._theta, self._P = _with_input_block(self._theta, self._P, self._B)
            p = self._p
            self._p, self._learn_input = self._theta.shape[1], True
            # a rule still warming up has not been tested: its B^i cannot be vouched for
            untested = np.flatnonzero(self._ref_count[: self._c] < self._detector.warmup)
            u_block = np.arange(p, self._p)
            self._P[untested[:, None], u_block, u_block] += self.rls_covariance
        if active:
            lower, upper = self._lower[winner], self._upper[winner]
            np.minimum(lower, z, out=lower)
            np.maximum(upper, z, out=upper)
            self._theta[idx], self._P[idx] = theta, P
            self._rev[idx] += 1
        else:
            self._append(z, theta[0], P[0], trace0[0])
        self._changes = ()
        if outcome is not None:
            fired = outcome.any
            self._detector.commit(outcome, self._ref_count, self._ref_sumsq, self._change_stat,
                                  restart=fired)
            if fired:
                self._changes = outcome.events(self.n_samples)
                self.n_changes += len(self._changes)
        self._memo = None  # the granules changed
        self.n_samples += 1

    def _initial(
        self, x: np.ndarray, u: np.ndarray, target: np.ndarray, s: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(1, p, n) initial model and (1, p, p) covariance of a rule created at ``x``."""
        nearest = None if s is None else int(np.argmax(s))
        prior = self._prior(x, u)
        if self.init_model == "inherit" and nearest is not None:
            theta = self._theta[nearest].copy()
        else:
            theta = np.zeros((self._p, self._n))
            if self.init_model == "paper":
                safe = np.where(x != 0.0, x, 1.0)
                theta[0] = np.where(x != 0.0, target / safe, target)
            if self._learn_input and self.input_model == "adaptive":
                theta[1 + self._n :] = self._B.T  # the known B, the prior guess of B^i
            elif self._learn_input and self.input_matrix is not None:
                theta[1 + self._n :] = self.input_matrix.T  # prior guess of B^i
        if self.init_covariance == "inherit" and nearest is not None:
            prior = prior + self._P[nearest]
        return theta[None], prior[None]

    def _append(self, z: np.ndarray, theta: np.ndarray, P: np.ndarray, trace0: float) -> None:
        """Store a new rule: point granule at ``z``, its model after one RLS step."""
        c = self._c
        if c == self._lower.shape[0]:
            self._grow()
        self._lower[c] = z
        self._upper[c] = z
        self._theta[c] = theta
        self._P[c] = P
        self._trace0[c] = trace0
        self._rev[c] = 1
        self._c = c + 1
        self.n_created += 1

    def _prior(self, x: np.ndarray, u: np.ndarray, p: int | None = None) -> np.ndarray:
        """Prior covariance ``P0`` of a rule created at ``(x, u)`` (``rls_prior``), on a
        regressor of length ``p`` (default: the learner's)."""
        p, n = self._p if p is None else p, self._n
        if self.rls_prior == "isotropic":
            return self.rls_covariance * np.eye(p)
        # phi_local = M phi = [1, (x - x_c)/h, u - u_c]; P0 = delta M^T M
        centre = np.concatenate((x, u))[: p - 1]
        inv_h = np.ones(p - 1)
        inv_h[:n] = 1.0 / (self.rho * self._scale)
        M = np.diag(np.concatenate(([1.0], inv_h)))
        M[1:, 0] = -centre * inv_h
        return self.rls_covariance * (M.T @ M)

    def _rls(
        self, theta: np.ndarray, P: np.ndarray, trace0: np.ndarray, phi: np.ndarray,
        target: np.ndarray, w: np.ndarray, shared: bool, pred: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One recursive least-squares step on ``r`` rules; returns new arrays, stores nothing.

        ``theta`` (r, p, n) models, ``P`` (r, p, p) covariances, ``trace0`` (r,) traces of the
        initial covariances (windup guard). Each rule sees the measurement
        ``y = h^T theta + noise`` with innovation variance ``d``: for local learning
        (``shared=False``) ``h = phi``, ``d = lam / w + phi^T P phi`` and its own error
        ``y - theta^T phi``; for global learning (``shared=True``) ``h = w phi``, a common
        ``d = lam + sum_j w_j^2 phi^T P_j phi`` and the common error of the blended estimate
        ``y - sum_j w_j theta_j^T phi``. With gain ``g = P h / d``: ``theta += g e^T`` and the
        Joseph form ``P = [(I - g h^T) P (I - g h^T)^T + r g g^T] / lam`` with
        ``r = d - h^T P h`` -- a congruence plus a positive semidefinite term, so ``P`` stays
        symmetric positive definite in floating point. It is evaluated as two rank-one
        corrections, ``GP = P - g (P h)^T`` then ``GP - (GP h - r g) g^T``, and symmetrised.
        ``P`` is divided by ``lam`` only while its trace stays within ``trace0``. ``pred``
        is ``phi @ theta`` when the caller has it already.
        """
        lam = self.forgetting
        if pred is None:
            pred = phi @ theta  # (r, n) local estimates theta_i^T phi
        Pphi = P @ phi  # (r, p)
        quad = Pphi @ phi  # (r,) phi^T P phi
        if shared:
            Ph = Pphi * w[:, None]
            hPh = w * w * quad
            d = lam + hPh.sum()
            g = Ph / d
            theta = theta + g[:, :, None] * (target - w @ pred)
            GP = P - g[:, :, None] * Ph[:, None, :]
            v = (GP @ phi) * w[:, None] - (d - hPh)[:, None] * g
        else:
            r = lam / w  # innovation variance beyond the model's: d - phi^T P phi
            g = Pphi / (r + quad)[:, None]
            theta = theta + g[:, :, None] * (target - pred)[:, None, :]
            GP = P - g[:, :, None] * Pphi[:, None, :]
            v = GP @ phi - r[:, None] * g
        # (I - g h^T) P (I - g h^T)^T + r g g^T = GP - (GP h - r g) g^T
        P = GP - v[:, :, None] * g[:, None, :]
        if lam < 1.0:
            trace = np.trace(P, axis1=1, axis2=2)
            P /= np.where(trace <= lam * trace0, lam, 1.0)[:, None, None]
        return theta, 0.5 * (P + P.transpose(0, 2, 1))

    def rule_base(self) -> RuleBase:
        """Read-only snapshot: granules, ``(a0, A, B)`` per rule and model revisions."""
        if self._n is None:
            n = self._declared_states() or 0
            m = 1 if self.input_matrix is None else self.input_matrix.shape[1]
            empty = np.zeros((0, n))
            return RuleBase(empty, np.zeros((0, n, n)), np.zeros((0, n, m)),
                            np.zeros(0, np.int64),
                            BoxGranules(empty, empty, self.rho, np.zeros(n), np.ones(n)))
        n, m, c = self._n, self._m, self._c
        theta = self._theta[:c]
        a0 = theta[:, 0, :]
        A = theta[:, 1 : 1 + n, :].transpose(0, 2, 1)
        if self._learn_input:
            B = theta[:, 1 + n :, :].transpose(0, 2, 1)
        else:
            B = np.repeat(self._B[None], c, axis=0)
        boxes = BoxGranules(self._lower[:c], self._upper[:c], self.rho, self._offset,
                            self._scale)
        return RuleBase(a0, A, B, self._rev[:c], boxes, self.estimate)

    @property
    def changes(self) -> tuple[ChangeEvent, ...]:
        """Detections of the last :meth:`learn_one` (empty if none; ``change_detection``)."""
        return self._changes

    def covariances(self) -> np.ndarray:
        """(c, p, p) copy of the RLS covariance matrices (for diagnostics and tests)."""
        return self._P[: self._c].copy()

    # ------------------------------------------------------------------ saving
    def state_dict(self) -> dict[str, Any]:
        """Everything learnt (:meth:`efuzzy.learner.Learner.state_dict`).

        ``n``, ``m`` (None before the first sample), ``rules`` (``c``), ``n_created``,
        ``n_samples``, ``n_changes``; once the dimensions are fixed, the arrays
        ``lower``, ``upper`` (c, n) granule supports in granulation coordinates, ``theta``
        (c, p, n) local models, ``P`` (c, p, p) RLS covariances, ``trace0`` (c,) traces of
        the initial covariances (the windup guard) and ``revision`` (c,). With
        ``input_model="adaptive"``, ``input_learned``: whether a detection has made ``B^i``
        part of the regression (``p = 1 + n + m``; a rule not re-opened since holds ``B``
        exactly: zero rows and columns of ``P``). With a change detector, its per-rule
        statistics (:mod:`efuzzy.change`) ``detector_count`` (c,), ``detector_sumsq`` (c,),
        ``detector_statistic`` (c,) and ``changes``, the ``[rule, statistic]`` pairs the
        last sample detected. The input matrix and the granulation map follow from the
        parameters.

        Raises
        ------
        StateError
            With a River detector (``change_detection`` other than ``"cusum"`` or
            ``"off"``): its per-rule state is River objects, which have no portable form.
        """
        self._saveable_detector()
        state: dict[str, Any] = {"n": self._n, "m": self._m, "rules": self._c,
                                 "n_created": self.n_created, "n_samples": self.n_samples,
                                 "n_changes": self.n_changes}
        if self._n is None:
            return state
        c = self._c
        for key, name in (("lower", "_lower"), ("upper", "_upper"), ("theta", "_theta"),
                          ("P", "_P"), ("trace0", "_trace0"), ("revision", "_rev")):
            state[key] = getattr(self, name)[:c].copy()
        if self.input_model == "adaptive":
            state["input_learned"] = self._learn_input
        if self._detector is not None:
            for key, name in _DETECTOR_ARRAYS:
                state[key] = getattr(self, name)[:c].copy()
            state["changes"] = [[e.rule, e.statistic] for e in self._changes]
        return state

    def _saveable_detector(self) -> None:
        if self.change_detection not in ("cusum", "off"):
            raise StateError(
                f"SSFBeM with change_detection={self.change_detection!r} cannot save or load "
                "its state: that detector's per-rule state is River objects, which have no "
                "portable (non-pickle) form; use change_detection='cusum' or 'off'")

    def load_state(self, state: Any) -> None:
        """Restore :meth:`state_dict` into this unfitted learner, checked: dimensions that
        agree with ``input_matrix`` and ``bounds``, granules with ``lower <= upper`` no
        wider than ``rho``, finite models, symmetric positive definite covariances (or, for
        a rule holding the known ``B`` under ``input_model="adaptive"``, exactly zero input
        rows and columns and the known ``B`` in its model), positive initial traces,
        non-negative revisions, finite non-negative detector statistics and consistent
        counters (``rules <= n_created <= n_samples``). On a problem the learner is
        unchanged."""
        self._saveable_detector()
        r = StateReader(state, "SSFBeM state")
        if self._n is not None or self.n_samples:
            raise StateError("SSFBeM.load_state needs an unfitted learner; this one has "
                             f"learnt {self.n_samples} samples (use a fresh instance)")
        n, m = r.int("n", 1, optional=True), r.int("m", 1, optional=True)
        samples = r.int("n_samples")
        created = r.int("n_created", 0, samples)
        c = r.int("rules", 0, created)
        changes = r.int("n_changes")
        if self._detector is None and changes:
            raise r.fail("n_changes", f"is {changes}, but change_detection='off' detects none")
        if n is None or m is None:
            if (n, m, samples, changes) != (None, None, 0, 0):
                raise StateError(f"SSFBeM state: n and m are fixed by the first sample; got "
                                 f"n={n}, m={m} after {samples} samples")
            r.finish()
            return
        declared = self._declared_states()
        if declared is not None and n != declared:
            raise r.fail("n", f"is {n}, but the parameters fix {declared} states")
        if self.input_matrix is not None and m != self.input_matrix.shape[1]:
            raise r.fail("m", f"is {m}, but input_matrix has {self.input_matrix.shape[1]} "
                         "columns")
        try:
            require_input_matrix(m, self.input_matrix, self.input_model)
        except ValidationError as exc:
            raise r.fail("m", f"is not possible with these parameters: {exc}") from None
        learned = self.input_model == "learned"
        if self.input_model == "adaptive":
            learned = r.value("input_learned")
            if not isinstance(learned, bool):
                raise r.fail("input_learned", f"must be true or false, got {learned!r}")
        held = m if self.input_model == "adaptive" else 0
        p = 1 + n + (m if learned else 0)
        lower, upper = r.array("lower", (c, n)), r.array("upper", (c, n))
        if np.any(lower > upper):
            raise r.fail("upper", "must be >= lower in every rule and state")
        if np.any(upper - lower > self.rho):
            raise r.fail("upper", f"holds a granule wider than rho = {self.rho!r}")
        theta = r.array("theta", (c, p, n))
        P = r.covariances("P", (c, p, p), held if learned else 0)
        if learned and held:  # a rule whose input block P holds exactly holds the known B
            holding = ~(P[:, p - m :].any(axis=(1, 2)) | P[:, :, p - m :].any(axis=(1, 2)))
            if np.any(theta[holding, p - m :] != self._known_input_matrix(n, m).T):
                raise r.fail("theta", "holds an input matrix other than the known B in a rule "
                             "whose covariance holds B exactly (zero input rows of P)")
        trace0 = r.array("trace0", (c,))
        if np.any(trace0 <= 0.0):
            raise r.fail("trace0", "must be positive")
        revision = r.array("revision", (c,), "i", low=0)
        detector = {}
        if self._detector is not None:
            detector = {name: r.array(key, (c,), "i" if key == "detector_count" else "f",
                                      low=0) for key, name in _DETECTOR_ARRAYS}
            if np.any((detector["_ref_count"] == 0) & (detector["_ref_sumsq"] != 0.0)):
                raise r.fail("detector_sumsq", "must be 0 for a rule whose detector_count is 0")
            last = r.value("changes")
            if not isinstance(last, list) or not all(
                    isinstance(e, list) and len(e) == 2 and type(e[0]) is int
                    and 0 <= e[0] < c and isinstance(e[1], float) and e[1] >= 0.0
                    for e in last):  # (inf: a residual where a rule's reference level is 0)
                raise r.fail("changes", f"must be a list of [rule, statistic] pairs with "
                             f"0 <= rule < {c} and a statistic >= 0, got {last!r}")
            if len(last) > changes:
                raise r.fail("changes", f"holds {len(last)} detections, more than n_changes = "
                             f"{changes}")
        r.finish()
        self._allocate(n, m)
        if learned and held:  # B^i joined the regression, as a detection did while learning
            self._theta, self._P = _with_input_block(self._theta, self._P, self._B)
            self._p, self._learn_input = p, True
        while self._lower.shape[0] < c:  # the capacity learning would have reached
            self._grow()
        for name, value in (("_lower", lower), ("_upper", upper), ("_theta", theta),
                            ("_P", P), ("_trace0", trace0), ("_rev", revision),
                            *detector.items()):
            getattr(self, name)[:c] = value
        self._c, self.n_created, self.n_samples = c, created, samples
        self.n_changes = changes
        if detector:
            self._changes = tuple(ChangeEvent(samples - 1, rule, statistic)
                                  for rule, statistic in last)
        self._memo = None

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict[str, Any]]:
        yield {}
        yield {"rho": 0.1, "estimate": "blend", "rls_update": "global"}
        yield {"rho": 0.2, "rls_update": "active", "init_model": "zero",
               "init_covariance": "prior", "rls_prior": "isotropic", "rls_covariance": 1e3}
        yield {"rho": 0.5, "init_model": "paper", "init_covariance": "prior",
               "forgetting": 0.98}
        yield {"rho": 0.2, "input_model": "learned", "estimate": "blend"}
        yield {"rho": 0.3, "coordinates": "minmax", "bounds": [[-1.5, 1.5], [-0.5, 0.5]]}
        yield {"rho": 0.3, "rls_update": "active", "input_model": "known",
               "change_detection": "off"}


#: The change detector's per-rule arrays: state entry, attribute.
_DETECTOR_ARRAYS = (("detector_count", "_ref_count"), ("detector_sumsq", "_ref_sumsq"),
                    ("detector_statistic", "_change_stat"))


def _with_input_block(
    theta: np.ndarray, P: np.ndarray, B: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Models ``(r, 1 + n, n)`` and covariances of the known-``B`` regression extended to the
    learned one, ``phi = [1, x, u]``: the new rows of ``theta`` hold ``B^T`` and the new rows
    and columns of ``P`` are zero, so RLS keeps ``B`` exactly until a covariance is
    re-opened, and the model predicts what it predicted before."""
    r, p, n = theta.shape
    m = B.shape[1]
    wide_theta = np.empty((r, p + m, n))
    wide_theta[:, :p] = theta
    wide_theta[:, p:] = B.T
    wide_P = np.zeros((r, p + m, p + m))
    wide_P[:, :p, :p] = P
    return wide_theta, wide_P
