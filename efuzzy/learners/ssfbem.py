"""SS-FBeM: State-Space Fuzzy-set-Based evolving Modelling (section 2 of the paper).

Rules ``R^i: IF x is M^i THEN x^i(k+1) = a0^i + A^i x(k) + B^i u(k)`` with trapezoidal
granules ``M^i``, built from scratch from a data stream. Every per-sample operation is
vectorised over rules (no Python loop over rules); rule storage grows geometrically.

The paper leaves several points open; each is a parameter here, and ``docs/paper-notes.md``
records the defaults chosen and what each alternative measured on Table 1.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from .. import granules
from .._validation import as_matrix, as_vector, check_choice, check_range
from ..errors import ValidationError
from ..learner import Learner
from ..types import RuleBase

__all__ = ["SSFBeM"]

COORDINATES = ("raw", "minmax")
RLS_UPDATES = ("winner", "active")
INIT_MODELS = ("inherit", "zero", "paper")
INPUT_MODELS = ("known", "learned")


class SSFBeM(Learner):
    """Evolving fuzzy state-space learner of the paper, section 2.

    Parameters
    ----------
    rho : float in (0, 1)
        Maximum granule width, eq. (exp), in granulation coordinates.
    input_matrix : (n, m) array or None
        Known input matrix ``B`` common to all rules (default ``[1, 0, ..., 0]^T``, as in the
        paper). Ignored (except for its column count) when ``input_model="learned"``.
    input_model : {"known", "learned"}
        ``"known"``: regress ``x(k+1) - B u(k)`` on ``[1, x(k)]``; ``"learned"``: regress
        ``x(k+1)`` on ``[1, x(k), u(k)]`` so each rule learns its own ``B^i``.
    coordinates : {"raw", "minmax"}
        Granulate raw states, or states min-max scaled to [0, 1] with ``bounds``.
    bounds : (n, 2) array or None
        Per-dimension [min, max] for ``coordinates="minmax"``.
    rls_update : {"winner", "active"}
        RLS updates only the winning (or new) rule ``i*`` -- the paper's text -- or every
        active rule, weighted by its normalised activation ``mu^ir``.
    init_model : {"inherit", "zero", "paper"}
        Local model of a new rule before its first RLS step: copy of the most similar rule's
        model; zero; or the paper's ``a0_psi = x_psi(k+1) / x_psi(k)`` with ``A = 0`` (with
        ``a0_psi = x_psi(k+1)`` where ``x_psi(k) = 0``, where the paper divides by zero).
    rls_covariance : float > 0
        Initial RLS covariance ``P0 = rls_covariance * I`` of a new rule.
    forgetting : float in (0, 1]
        RLS forgetting factor (1 = no forgetting).
    """

    def __init__(
        self,
        rho: float = 0.3,
        input_matrix: Any = None,
        input_model: str = "known",
        coordinates: str = "raw",
        bounds: Any = None,
        rls_update: str = "winner",
        init_model: str = "inherit",
        rls_covariance: float = 1e3,
        forgetting: float = 1.0,
    ) -> None:
        self.rho = check_range("rho", rho, 0.0, 1.0, low_open=True, high_open=True)
        self.input_model = check_choice("input_model", input_model, INPUT_MODELS)
        self.coordinates = check_choice("coordinates", coordinates, COORDINATES)
        self.rls_update = check_choice("rls_update", rls_update, RLS_UPDATES)
        self.init_model = check_choice("init_model", init_model, INIT_MODELS)
        self.rls_covariance = check_range("rls_covariance", rls_covariance, 0.0, low_open=True)
        self.forgetting = check_range("forgetting", forgetting, 0.0, 1.0, low_open=True)
        self.input_matrix = None if input_matrix is None else as_matrix(
            "input_matrix", input_matrix, (None, None)
        )
        if self.coordinates == "minmax":
            if bounds is None:
                raise ValidationError(
                    "bounds must be given as an (n, 2) array of [min, max] per state when "
                    "coordinates='minmax'"
                )
            b = as_matrix("bounds", bounds, (None, 2))
            if np.any(b[:, 1] <= b[:, 0]):
                raise ValidationError(f"bounds must have max > min in every row, got {b.tolist()}")
            self.bounds = b
        else:
            self.bounds = None if bounds is None else as_matrix("bounds", bounds, (None, 2))
        self._reset()

    # ------------------------------------------------------------------ state
    def _reset(self) -> None:
        self._n: int | None = None
        self._m: int | None = None
        self._c = 0
        self.n_created = 0
        self.n_samples = 0

    def _allocate(self, n: int, m: int) -> None:
        if self.input_matrix is not None and self.input_matrix.shape[0] != n:
            raise ValidationError(
                f"input_matrix must have {n} rows (the state dimension), "
                f"got shape {self.input_matrix.shape}"
            )
        if self.bounds is not None and self.bounds.shape[0] != n:
            raise ValidationError(
                f"bounds must have {n} rows (the state dimension), got shape {self.bounds.shape}"
            )
        self._n, self._m = n, m
        if self.input_matrix is not None:
            self._B = self.input_matrix.copy()
        else:
            self._B = np.zeros((n, m))
            self._B[0, 0] = 1.0
        if self.coordinates == "minmax":
            self._offset = self.bounds[:, 0].copy()
            self._scale = self.bounds[:, 1] - self.bounds[:, 0]
        else:
            self._offset, self._scale = np.zeros(n), np.ones(n)
        p = 1 + n + (m if self.input_model == "learned" else 0)
        self._p = p
        cap = 16
        self._lower = np.empty((cap, n))
        self._upper = np.empty((cap, n))
        self._theta = np.empty((cap, p, n))  # x(k+1) ~ theta^T phi
        self._P = np.empty((cap, p, p))
        self._rev = np.empty(cap, dtype=np.int64)

    def _grow(self) -> None:
        cap = 2 * self._lower.shape[0]
        for name in ("_lower", "_upper", "_theta", "_P", "_rev"):
            old = getattr(self, name)
            new = np.empty((cap,) + old.shape[1:], dtype=old.dtype)
            new[: self._c] = old[: self._c]
            setattr(self, name, new)

    # ------------------------------------------------------------ validation
    def _check(self, x: Any, u: Any, x_next: Any = None, learning: bool = True):
        n = self._n
        x = as_vector("x", x, n)
        u = as_vector("u", u, self._m)
        if x_next is not None or learning:
            x_next = as_vector("x_next", x_next, x.shape[0])
        if n is None and self.input_matrix is not None and self.input_matrix.shape[1] != u.size:
            raise ValidationError(
                f"u must have length {self.input_matrix.shape[1]} (columns of input_matrix), "
                f"got length {u.size}"
            )
        return x, u, x_next

    # --------------------------------------------------------------- helpers
    def _regressor(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        if self.input_model == "learned":
            return np.concatenate(([1.0], x, u))
        return np.concatenate(([1.0], x))

    def _target(self, u: np.ndarray, x_next: np.ndarray) -> np.ndarray:
        return x_next if self.input_model == "learned" else x_next - self._B @ u

    def _activations(self, z: np.ndarray):
        c = self._c
        return granules.activations(z, self._lower[:c], self._upper[:c], self.rho)

    # ------------------------------------------------------------------- API
    @property
    def n_rules(self) -> int:
        return self._c

    def predict_one(self, x: Any, u: Any) -> np.ndarray | None:
        """A-priori one-step estimate, eq. (outest).

        When no rule is active at ``x`` the most similar rule's model is used (the state lies
        in unexplored space, where the paper would create a rule with no model yet); None if
        the learner has no rule.
        """
        if self._c == 0:
            as_vector("x", x)
            as_vector("u", u)
            return None
        x, u, _ = self._check(x, u, learning=False)
        c = self._c
        z = (x - self._offset) / self._scale
        _, mu_r = self._activations(z)
        phi = self._regressor(x, u)
        theta = self._theta[:c]
        if not mu_r.any():
            i = int(np.argmax(granules.similarity(z, self._lower[:c], self._upper[:c])))
            y = phi @ theta[i]
        else:
            idx = np.flatnonzero(mu_r)
            y = mu_r[idx] @ np.einsum("p,ipn->in", phi, theta[idx])
        return y if self.input_model == "learned" else y + self._B @ u

    def learn_one(self, x: Any, u: Any, x_next: Any) -> None:
        """Structural and parametric update from the transition ``(x(k), u(k), x(k+1))``.

        1. Activations of ``x(k)``, eqs. (sss), (exp), (boundc).
        2. No active rule: create a point granule at ``x(k)`` and initialise its model
           (``init_model``). Otherwise expand the support of the most similar expandable
           granule ``i*`` to include ``x(k)`` and move its core to the midpoint.
        3. RLS step on ``i*`` (or on every active rule, ``rls_update="active"``).
        """
        x, u, x_next = self._check(x, u, x_next)
        if self._n is None:
            self._allocate(x.shape[0], u.shape[0])
        z = (x - self._offset) / self._scale
        phi = self._regressor(x, u)
        target = self._target(u, x_next)
        c = self._c
        mu, mu_r = self._activations(z) if c else (np.zeros(0), np.zeros(0))
        if mu.any():
            winner = int(np.argmax(np.where(mu > 0, mu, -np.inf)))
            lo, hi = self._lower[winner], self._upper[winner]
            np.minimum(lo, z, out=lo)
            np.maximum(hi, z, out=hi)
            if self.rls_update == "winner":
                idx, w = np.array([winner]), np.ones(1)
            else:
                idx = np.flatnonzero(mu_r)
                w = mu_r[idx]
        else:
            winner = self._create(z, x, u, x_next)
            idx, w = np.array([winner]), np.ones(1)
        self._rls(idx, w, phi, target)
        self.n_samples += 1

    def _create(self, z: np.ndarray, x: np.ndarray, u: np.ndarray, x_next: np.ndarray) -> int:
        c = self._c
        if c == self._lower.shape[0]:
            self._grow()
        self._lower[c] = z
        self._upper[c] = z
        theta = self._theta[c]
        if self.init_model == "inherit" and c > 0:
            nearest = int(np.argmax(granules.similarity(z, self._lower[:c], self._upper[:c])))
            theta[:] = self._theta[nearest]
        else:
            theta[:] = 0.0
            if self.init_model == "paper":
                target = self._target(u, x_next)
                safe = np.where(x != 0.0, x, 1.0)
                theta[0] = np.where(x != 0.0, target / safe, target)
        self._P[c] = self.rls_covariance * np.eye(self._p)
        self._rev[c] = 0
        self._c = c + 1
        self.n_created += 1
        return c

    def _rls(self, idx: np.ndarray, w: np.ndarray, phi: np.ndarray, target: np.ndarray) -> None:
        """Weighted recursive least squares with forgetting, Joseph-stabilised.

        For each selected rule: ``g = P phi / (lam / w + phi^T P phi)``,
        ``theta += g (y - theta^T phi)^T`` and
        ``P = [(I - g phi^T) P (I - g phi^T)^T + (lam / w) g g^T] / lam``, which keeps ``P``
        symmetric positive definite in floating point.
        """
        lam = self.forgetting
        P = self._P[idx]  # (r, p, p)
        theta = self._theta[idx]  # (r, p, n)
        Pphi = P @ phi  # (r, p)
        r = lam / w  # (r,)
        denom = r + Pphi @ phi
        g = Pphi / denom[:, None]
        err = target[None, :] - np.einsum("p,rpn->rn", phi, theta)
        theta += g[:, :, None] * err[:, None, :]
        I_gphi = np.eye(self._p)[None] - g[:, :, None] * phi[None, None, :]
        P = I_gphi @ P @ I_gphi.transpose(0, 2, 1) + r[:, None, None] * (
            g[:, :, None] * g[:, None, :]
        )
        P /= lam
        self._P[idx] = 0.5 * (P + P.transpose(0, 2, 1))
        self._theta[idx] = theta
        self._rev[idx] += 1

    def rule_base(self) -> RuleBase:
        """Read-only snapshot: granules, ``(a0, A, B)`` per rule and model revisions."""
        n = self._n or 0
        m = self._m or (self.input_matrix.shape[1] if self.input_matrix is not None else 1)
        c = self._c
        if self._n is None:
            empty = np.zeros((0, n))
            return RuleBase(empty, empty, empty, np.zeros((0, n, n)), np.zeros((0, n, m)),
                            np.zeros(0, np.int64), self.rho, np.zeros(n), np.ones(n))
        theta = self._theta[:c]
        a0 = theta[:, 0, :]
        A = theta[:, 1 : 1 + n, :].transpose(0, 2, 1)
        if self.input_model == "learned":
            B = theta[:, 1 + n :, :].transpose(0, 2, 1)
        else:
            B = np.broadcast_to(self._B, (c, n, m))
        return RuleBase(
            self._lower[:c], self._upper[:c], a0, A, B, self._rev[:c], self.rho,
            self._offset, self._scale,
        )

    def covariances(self) -> np.ndarray:
        """(c, p, p) copy of the RLS covariance matrices (for diagnostics and tests)."""
        return self._P[: self._c].copy()

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict[str, Any]]:
        yield {}
        yield {"rho": 0.1, "rls_update": "active", "init_model": "zero"}
        yield {"rho": 0.5, "init_model": "paper", "forgetting": 0.98}
        yield {"rho": 0.2, "input_model": "learned"}
        yield {"rho": 0.3, "coordinates": "minmax", "bounds": [[-1.5, 1.5], [-0.5, 0.5]]}
