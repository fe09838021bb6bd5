r"""The PDC law, eq. (controlest), applied to a rule base and per-rule gains.

.. math::

    u(k) = \sum_i \mu^{ir}(x(k)) \left( K^i x(k) + u_0^i \right)

One implementation for the online controller (:class:`efuzzy.controller.PDCController`) and
the frozen policy (:func:`efuzzy.load_policy`): both apply the same law, bit for bit. The
fallbacks (``"keep"``, ``"withhold"``, ``"relax"``), the ``unexplored`` rule and the
tracking form with a target ``(r(k), r(k+1))`` are those of :mod:`efuzzy.controller`.

numpy only: a deployed policy needs nothing else.
"""

from __future__ import annotations

import numpy as np

from .types import RuleBase

__all__ = ["acting_rules", "pdc_input", "FALLBACKS", "UNEXPLORED", "TRACKING"]

#: What a rule without certified gains contributes (:mod:`efuzzy.controller`).
FALLBACKS = ("keep", "withhold", "relax")
#: What a state that no rule covers gets (:mod:`efuzzy.controller`).
UNEXPLORED = ("nearest", "zero")
#: How a reference is followed (:mod:`efuzzy.online`).
TRACKING = ("feedforward", "shift")


def acting_rules(rb: RuleBase, x: np.ndarray, unexplored: str) -> tuple[np.ndarray, np.ndarray]:
    """Rules acting at ``x`` and their weights ``mu^ir``, eq. (boundc).

    With no rule active, ``unexplored="nearest"`` gives the most similar rule with weight 1
    and ``"zero"`` gives none.
    """
    if rb.n_rules == 0:
        return np.zeros(0, dtype=np.intp), np.zeros(0)
    mu = rb.activations(x)
    idx = np.flatnonzero(mu)
    if idx.size == 0 and unexplored == "nearest":
        return np.array([rb.nearest(x)]), np.ones(1)
    return idx, mu[idx]


def pdc_input(
    rb: RuleBase, x: np.ndarray, K: np.ndarray, u0: np.ndarray, revision: np.ndarray,
    n_inputs: int, fallback: str, unexplored: str,
    target: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """PDC input at ``x``, eq. (controlest): ``(u, K-part of u)``.

    Parameters
    ----------
    rb : the rule base (memberships and, for tracking, the local models).
    x : the state (the tracking error's origin is ``target[0]`` when tracking).
    K, u0 : (r, m, n) gains and (r, m) offsets per rule, ``r >= rb.n_rules``.
    revision : (r,) the model revision each rule's gains were certified for, ``-1`` for a
        rule without gains.
    n_inputs : ``m`` (the size of a zero input).
    fallback : ``"keep"`` sums every acting rule (a rule without gains contributes nothing);
        otherwise rules without gains are left out and the weights renormalised.
    unexplored : see :func:`acting_rules`.
    target : ``(r(k), r(k+1))`` for the tracking law with per-rule feedforward
        (:mod:`efuzzy.controller`), or None.
    """
    idx, w = acting_rules(rb, x, unexplored)
    if fallback != "keep":
        keep = revision[idx] >= 0
        idx, w = idx[keep], w[keep]
    if idx.size == 0:
        zero = np.zeros(n_inputs)
        return zero, zero.copy()
    if fallback != "keep":
        w = w / w.sum()
    if target is None:
        lin = w @ (K[idx] @ x)
        return lin + w @ u0[idx], lin
    r, r_next = target
    lin = w @ (K[idx] @ (x - r))
    ff = np.einsum("cmn,cn->cm", np.linalg.pinv(rb.B[idx]), r_next - rb.A[idx] @ r)
    ff[revision[idx] < 0] = 0.0  # under "keep", a rule without gains contributes nothing
    return lin + w @ (u0[idx] + ff), lin
