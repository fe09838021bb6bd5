"""``ets``: evolving Takagi-Sugeno models (Angelov & Filev, IEEE SMC-B 34(1), 2004).

A second evolving fuzzy family behind the same interface as SS-FBeM: Gaussian antecedents
around focal points chosen by recursive potential (subtractive) clustering, and state-space
local models ``x^i(k+1) = a0^i + A^i x(k) + B^i u(k)`` learnt by fuzzily weighted recursive
least squares. Native implementation of the paper's recursions, vectorised over rules.

One sample ``z(k) = [x(k); x(k+1)]`` (clustering coordinates, ``(x - offset) / scale``, the
joint input-output vector of eTS) at time ``k = 1, 2, ...``:

1. Potential of the new sample with respect to the ``k - 1`` earlier ones (eTS eq. (13)),
   from the running sums ``sigma = sum_l ||z(l)||^2`` and ``beta = sum_l z(l)``::

       P(z(k)) = (k - 1) / ((k - 1) (||z(k)||^2 + 1) + sigma - 2 z(k) . beta)

2. Potentials of the focal points ``z*_i`` (eTS eq. (17)), with ``d_i`` the distance from
   ``z(k)`` to ``z*_i`` (the exact recursion of ``P(z*) = 1 / (1 + mean ||z* - z(l)||^2)``)::

       P(z*_i) <- (k - 1) P(z*_i) / (k - 2 + P(z*_i) + P(z*_i) d_i^2)

3. Structure: if ``P(z(k)) > max_i P(z*_i)`` the sample becomes a focal point. It replaces
   the closest one (keeping its model) when it is close to it,
   ``P(z(k)) / max_i P(z*_i) - d_min / r >= 1``; otherwise it starts a new rule whose model
   is the activation-weighted mean of the current models (the nearest model where no rule is
   active) with covariance ``omega I``.
4. Local learning: every rule active at ``x(k)`` takes one weighted RLS step with weight
   ``mu^ir(x(k))`` (:func:`~efuzzy.learners._rls.weighted_rls`); where no rule is active the
   nearest rule learns with weight 1.

Antecedents are on the state only: ``tau^i(x) = exp(-4 ||(x_z - x*_i) / r||^2)`` with ``x*_i``
the state part of ``z*_i`` (eTS's ``alpha = 4 / r^2``). A rule is *active* where ``tau^i``
exceeds ``threshold`` (default ``exp(-4)``: within radius ``r`` of its focal point), and the
normalised activations ``mu^ir`` (eq. (boundc)) are taken over the active rules
(:class:`~efuzzy.memberships.GaussianClusters`); the estimate is their blend, eq. (outest).
With ``threshold = 0`` every rule whose membership does not underflow is active, as in the
paper's untruncated blend.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import numpy as np

from .._validation import as_matrix, check_choice, check_range
from ..errors import ValidationError
from ..learner import Learner
from ..memberships import GaussianClusters, gaussian_memberships
from ..state import StateReader
from ..types import RuleBase
from ._common import InputModel, Samples, state_dimensions, unfitted
from ._rls import weighted_rls

__all__ = ["ETS"]

COORDINATES = ("raw", "minmax")
#: Default activation threshold: a rule is active within radius ``r`` of its focal point.
THRESHOLD = math.exp(-4.0)
_ONE = np.ones(1)


class ETS(Learner):
    """Evolving Takagi-Sugeno learner with state-space local models (module docstring).

    Parameters
    ----------
    radius : float > 0
        Cluster radius ``r`` in clustering coordinates: the Gaussian width (``alpha = 4/r^2``)
        and the scale of the replacement test ``d_min / r``.
    threshold : float in [0, 1)
        A rule is active where its membership exceeds it (default ``exp(-4)``).
    omega : float > 0
        Initial covariance of a new rule's RLS (``omega I``; Angelov & Filev use 100-10^4).
    forgetting : float in (0, 1]
        RLS forgetting factor (1 = none, as in the paper), with the windup guard of
        :func:`~efuzzy.learners._rls.weighted_rls`.
    coordinates : {"raw", "minmax"}
        Cluster raw states, or states min-max scaled to [0, 1] with ``bounds``.
    bounds : (n, 2) array or None
        Per-dimension [min, max] for ``coordinates="minmax"``.
    input_model : {"known", "learned"}
        ``"known"``: a common input matrix (``[1, 0, ..., 0]^T`` by default for one input, as
        in the paper; ``input_matrix`` required for several inputs); ``"learned"``: each rule
        learns its own ``B^i``.
    input_matrix : (n, m) array or None
        See ``input_model``.
    """

    def __init__(
        self,
        radius: float = 0.3,
        threshold: float = THRESHOLD,
        omega: float = 1000.0,
        forgetting: float = 1.0,
        coordinates: str = "raw",
        bounds: Any = None,
        input_model: str = "known",
        input_matrix: Any = None,
    ) -> None:
        self.radius = check_range("radius", radius, 0.0, low_open=True)
        self.threshold = check_range("threshold", threshold, 0.0, 1.0, high_open=True)
        self.omega = check_range("omega", omega, 0.0, low_open=True)
        self.forgetting = check_range("forgetting", forgetting, 0.0, 1.0, low_open=True)
        self.coordinates = check_choice("coordinates", coordinates, COORDINATES)
        if self.coordinates == "minmax" and bounds is None:
            raise ValidationError(
                "bounds must be given as an (n, 2) array of [min, max] per state when "
                "coordinates='minmax'")
        self.bounds = None if bounds is None else as_matrix("bounds", bounds, (None, 2))
        if self.bounds is not None and np.any(self.bounds[:, 1] <= self.bounds[:, 0]):
            raise ValidationError(
                f"bounds must have max > min in every row, got {self.bounds.tolist()}")
        self._inputs = InputModel(input_model, input_matrix)
        self.input_model = self._inputs.input_model
        self.input_matrix = self._inputs.input_matrix
        states = self._inputs.states
        if self.bounds is not None and states is not None and self.bounds.shape[0] != states:
            raise ValidationError(
                f"bounds has {self.bounds.shape[0]} rows but input_matrix has {states}; both "
                "must have one row per state")
        if states is None and self.bounds is not None:
            self._samples = Samples(self.bounds.shape[0], self._inputs.inputs, self._inputs,
                                    "bounds")
        else:
            self._samples = Samples(states, self._inputs.inputs, self._inputs)
        self._c = 0
        self.n_samples = 0
        self.n_created = 0
        self.n_replaced = 0

    # ------------------------------------------------------------------ state
    def _allocate(self, n: int, m: int) -> None:
        if self.coordinates == "minmax":
            self._offset = self.bounds[:, 0].copy()
            self._scale = self.bounds[:, 1] - self.bounds[:, 0]
        else:
            self._offset, self._scale = np.zeros(n), np.ones(n)
        p, cap = self._inputs.width(n, m), 16
        self._focal = np.zeros((cap, 2 * n))  # z*_i = [x*_i; y*_i]
        self._potential = np.zeros(cap)
        self._theta = np.zeros((cap, p, n))
        self._P = np.zeros((cap, p, p))
        self._rev = np.zeros(cap, dtype=np.int64)
        self._beta = np.zeros(2 * n)
        self._sigma = 0.0

    def _grow(self) -> None:
        cap = 2 * self._focal.shape[0]
        for name in ("_focal", "_potential", "_theta", "_P", "_rev"):
            old = getattr(self, name)
            new = np.zeros((cap,) + old.shape[1:], dtype=old.dtype)
            new[: self._c] = old[: self._c]
            setattr(self, name, new)

    def _coords(self, x: np.ndarray) -> np.ndarray:
        return (x - self._offset) / self._scale

    def _memberships(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Raw memberships and normalised activations of ``x`` (the snapshot's own)."""
        c, n = self._c, self._samples.n
        return gaussian_memberships(self._coords(x), self._focal[:c, :n], self.radius,
                                    self.threshold)

    # ------------------------------------------------------------------- API
    @property
    def n_rules(self) -> int:
        return self._c

    def n_active(self, x: Any) -> int:
        """Number of rules whose membership at ``x`` exceeds ``threshold`` (no snapshot)."""
        x = self._samples.check_state(x)
        return 0 if self._c == 0 else int(np.count_nonzero(self._memberships(x)[1]))

    def predict_one(self, x: Any, u: Any) -> np.ndarray | None:
        """Blend of the active rules' local estimates, eq. (outest); the nearest rule's where
        none is active; None before the first sample."""
        x, u = self._samples.check(x, u)
        if self._c == 0:
            return None
        tau, mu = self._memberships(x)
        phi = self._inputs.regressor(x, u)
        idx = np.flatnonzero(mu)
        if idx.size == 0:
            y = phi @ self._theta[int(tau.argmax())]
        else:
            y = mu[idx] @ (phi @ self._theta[idx])
        return self._inputs.output(y, u)

    def learn_one(self, x: Any, u: Any, x_next: Any) -> None:
        """Clustering and weighted RLS on ``(x(k), u(k), x(k+1))`` (module docstring).

        Everything is computed before anything is stored: invalid input, or a sample so large
        that the update would overflow, raises :class:`~efuzzy.errors.ValidationError` and
        leaves the learner unchanged.
        """
        x, u = self._samples.check(x, u)
        x_next = self._samples.check_next(x, x_next)
        before = None
        if self._samples.n is None:
            before = dict(self.__dict__)
            n, m = x.shape[0], u.shape[0]
            self._inputs.fix(n, m)
            self._allocate(n, m)
            self._samples.n, self._samples.m = n, m
        try:
            update = self._update(x, u, x_next)
        except ValidationError:
            if before is not None:
                self._inputs.B = None
                self._samples.n = self._samples.m = None
                self.__dict__.clear()
                self.__dict__.update(before)
            raise
        self._store(*update)

    def _update(self, x: np.ndarray, u: np.ndarray, x_next: np.ndarray) -> tuple:
        """The new state of the learner after one sample, computed without storing it."""
        n, c, k = self._samples.n, self._c, self.n_samples + 1
        z = np.concatenate((self._coords(x), self._coords(x_next)))
        focal, potential = self._focal[:c].copy(), self._potential[:c].copy()
        theta, P = self._theta[:c].copy(), self._P[:c].copy()
        if c == 0:
            action, pz = "create", 1.0
            new_theta = self._inputs.initial(n, self._samples.m)
        else:
            d2 = np.add.reduce((focal - z) ** 2, axis=1)
            potential = (k - 1) * potential / (k - 2 + potential + potential * d2)
            pz = (k - 1) / ((k - 1) * (z @ z + 1.0) + self._sigma - 2.0 * (z @ self._beta))
            best = float(potential.max())
            action = None
            if pz > best:
                closest = int(d2.argmin())
                if pz / best - math.sqrt(d2[closest]) / self.radius >= 1.0:
                    action = "replace"
                else:
                    action = "create"
                    tau, mu = gaussian_memberships(z[:n], focal[:, :n], self.radius,
                                                   self.threshold)
                    new_theta = (np.tensordot(mu, theta, 1) if mu.any()
                                 else theta[int(tau.argmax())].copy())
        rev = self._rev[:c].copy()
        if action == "replace":
            focal[closest], potential[closest] = z, pz
        elif action == "create":
            p = theta.shape[1] if c else self._inputs.width(n, self._samples.m)
            focal = np.vstack([focal, z[None]])
            potential = np.append(potential, pz)
            theta = np.concatenate([theta, new_theta[None]])
            P = np.concatenate([P, self.omega * np.eye(p)[None]])
            rev = np.append(rev, 0)
        tau, mu = gaussian_memberships(z[:n], focal[:, :n], self.radius, self.threshold)
        idx = np.flatnonzero(mu)
        w = mu[idx]
        if idx.size == 0:
            idx, w = np.array([int(tau.argmax())]), _ONE
        trace0 = np.full(idx.size, self.omega * theta.shape[1])
        phi = self._inputs.regressor(x, u)
        t_new, p_new = weighted_rls(theta[idx], P[idx], trace0, phi,
                                    self._inputs.target(u, x_next), w, self.forgetting)
        # the running sums too: an overflowing ||z||^2 would poison every later potential
        if not math.isfinite(np.add.reduce(t_new, None) + np.add.reduce(p_new, None) + pz
                             + z @ z):
            raise ValidationError(
                f"the sample x={x.tolist()}, u={u.tolist()}, x_next={x_next.tolist()} is too "
                "large for a finite update; scale the data (coordinates='minmax') or the "
                "prior (omega)")
        theta[idx], P[idx] = t_new, p_new
        rev[idx] += 1
        return z, focal, potential, theta, P, rev, action

    def _store(self, z, focal, potential, theta, P, rev, action) -> None:
        c = focal.shape[0]
        while c > self._focal.shape[0]:
            self._grow()
        self._focal[:c], self._potential[:c] = focal, potential
        self._theta[:c], self._P[:c], self._rev[:c] = theta, P, rev
        self._c = c
        self._beta += z
        self._sigma += float(z @ z)
        self.n_created += action == "create"
        self.n_replaced += action == "replace"
        self.n_samples += 1

    def rule_base(self) -> RuleBase:
        """Read-only snapshot: Gaussian clusters, ``(a0, A, B)`` per rule and revisions."""
        n, c = self._samples.n, self._c
        if n is None:
            n = self._samples.states or 0
            m = self._samples.inputs or 1
            empty = np.zeros((0, n))
            clusters = GaussianClusters(empty, empty, self.threshold, np.zeros(n), np.ones(n))
            return RuleBase(empty, np.zeros((0, n, n)), np.zeros((0, n, m)),
                            np.zeros(0, np.int64), clusters)
        a0, A, B = self._inputs.split(self._theta[:c], n)
        clusters = GaussianClusters(self._focal[:c, :n], np.full((c, n), self.radius),
                                    self.threshold, self._offset, self._scale)
        return RuleBase(a0, A, B, self._rev[:c], clusters)

    def potentials(self) -> np.ndarray:
        """(c,) copy of the focal points' potentials (for diagnostics and tests)."""
        return self._potential[: self._c].copy()

    # ------------------------------------------------------------------ saving
    def state_dict(self) -> dict[str, Any]:
        """Everything learnt (:meth:`efuzzy.learner.Learner.state_dict`): ``n``, ``m``
        (None before the first sample), ``rules`` (``c``), ``n_samples``, ``n_created``,
        ``n_replaced``, ``sigma`` (the running sum of ``||z||^2``) and the arrays ``focal``
        (c, 2n) focal points, ``potential`` (c,), ``theta`` (c, p, n), ``P`` (c, p, p),
        ``revision`` (c,) and ``beta`` (2n,) (the running sum of ``z``)."""
        n, c = self._samples.n, self._c
        state: dict[str, Any] = {"n": n, "m": self._samples.m, "rules": c,
                                 "n_samples": self.n_samples, "n_created": self.n_created,
                                 "n_replaced": self.n_replaced}
        if n is not None:
            state["sigma"] = self._sigma
            for key, name in (("focal", "_focal"), ("potential", "_potential"),
                              ("theta", "_theta"), ("P", "_P"), ("revision", "_rev")):
                state[key] = getattr(self, name)[:c].copy()
            state["beta"] = self._beta.copy()
        return state

    def load_state(self, state: Any) -> None:
        """Restore :meth:`state_dict` into this unfitted learner, checked: dimensions,
        finite focal points, potentials and models, symmetric positive definite
        covariances, non-negative revisions and counters (``rules <= n_created``,
        ``n_created + n_replaced <= n_samples``). On a problem the learner is unchanged."""
        r = StateReader(state, "ETS state")
        unfitted(self, self._samples.n is not None)
        samples = r.int("n_samples")
        created = r.int("n_created", 0, samples)
        replaced = r.int("n_replaced", 0, samples - created)
        c = r.int("rules", 0, created)
        dims = state_dimensions(r, self._samples, self._inputs, samples)
        if dims is None:
            r.finish()
            return
        n, m = dims
        p = self._inputs.width(n, m)
        sigma = r.float("sigma", 0.0)
        focal, potential = r.array("focal", (c, 2 * n)), r.array("potential", (c,))
        theta, P = r.array("theta", (c, p, n)), r.covariances("P", (c, p, p))
        revision, beta = r.array("revision", (c,), "i", low=0), r.array("beta", (2 * n,))
        r.finish()
        self._inputs.fix(n, m)
        self._allocate(n, m)
        self._samples.n, self._samples.m = n, m
        while self._focal.shape[0] < c:  # the capacity learning would have reached
            self._grow()
        for name, value in (("_focal", focal), ("_potential", potential), ("_theta", theta),
                            ("_P", P), ("_rev", revision)):
            getattr(self, name)[:c] = value
        self._beta, self._sigma, self._c = beta, sigma, c
        self.n_samples, self.n_created = samples, created
        self.n_replaced = replaced

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict[str, Any]]:
        yield {}
        yield {"radius": 0.5, "threshold": 0.0, "omega": 100.0}
        yield {"radius": 0.2, "forgetting": 0.95, "input_model": "learned",
               "input_matrix": [[1.0], [0.0]]}
        yield {"radius": 0.3, "coordinates": "minmax", "bounds": [[-1.5, 1.5], [-0.5, 0.5]]}
