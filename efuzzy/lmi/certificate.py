"""The independent certificate: eigenvalues of every LMI block at the returned point.

Nothing here knows which backend produced ``y``. :func:`check` evaluates every block
``F_b(y)`` of an :class:`~efuzzy.lmi.problem.LMIProblem` from the problem's own data and
compares its smallest eigenvalue with the problem's ``margin``; only a point that passes
yields gains. :func:`lyapunov_decrease` and :func:`spectral_radius` check the closed-loop
consequences a designer claims (``G^T P_next G < P_now``, Schur stability) directly on the
gains it is about to release, so rounding in ``K = Q X^-1`` cannot slip through either.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .problem import LMIProblem

__all__ = ["Certificate", "check", "lyapunov_decrease", "spectral_radius"]


@dataclass(frozen=True)
class Certificate:
    """Outcome of :func:`check`.

    ``margins[b] = lambda_min(F_b(y)) - margin``; ``worst`` is their minimum (``-inf`` for an
    unusable ``y``) and ``ok`` is ``worst >= 0``.
    """

    ok: bool
    worst: float
    worst_block: str
    margins: np.ndarray
    message: str = ""


def check(problem: LMIProblem, y: np.ndarray | None) -> Certificate:
    """Certify ``y`` for ``problem``: every ``F_b(y) >= margin I`` by its eigenvalues.

    Parameters
    ----------
    problem : the LMI problem (its own ``G``, ``g0``, ``margin``; no backend involved).
    y : the decision vector a solver returned (or None).
    """
    st = problem.structure
    if y is None:
        return Certificate(False, -np.inf, "", np.full(st.n_blocks, -np.inf), "no point")
    y = np.asarray(y, dtype=float)
    if y.shape != (st.n_var,) or not np.isfinite(y).all():
        return Certificate(
            False, -np.inf, "", np.full(st.n_blocks, -np.inf),
            f"y must be a finite vector of length {st.n_var}, got shape {y.shape}",
        )
    if st.n_blocks == 0:
        return Certificate(True, np.inf, "", np.zeros(0))
    index, factor = st.padded_gather
    s = problem._svec_values_padded(y)
    margins = np.linalg.eigvalsh(s[index] * factor)[:, 0] - problem.margin
    b = int(margins.argmin())
    worst = float(margins[b])
    ok = bool(worst >= 0.0)
    name = st.block_names[b]
    msg = "" if ok else (
        f"block {name!r}: lambda_min(F) = {worst + problem.margin:.3e} < margin "
        f"{problem.margin:.1e}"
    )
    return Certificate(ok, worst, name, margins, msg)


def lyapunov_decrease(g: np.ndarray, p_now: np.ndarray, p_next: np.ndarray) -> np.ndarray:
    """``lambda_min(P_now - G^T P_next G)`` for stacks ``(N, n, n)``: > 0 means decrease.

    Divided by ``trace(P_now)`` so the figure does not depend on the scale of ``P``.
    """
    d = p_now - np.swapaxes(g, -1, -2) @ p_next @ g  # eigvalsh reads one triangle only
    scale = np.abs(np.trace(p_now, axis1=-2, axis2=-1)) + np.finfo(float).tiny
    return np.linalg.eigvalsh(d)[..., 0] / scale


def spectral_radius(g: np.ndarray) -> np.ndarray:
    """Spectral radius of each matrix of a stack ``(N, n, n)``."""
    return np.max(np.abs(np.linalg.eigvals(g)), axis=-1)
