"""Granule geometry of SS-FBeM: expansion regions, similarity and activations.

Pure, vectorised functions over a whole rule base, shared by the learner (which mutates the
granules) and by the read-only :class:`~efuzzy.types.RuleBase` snapshot (which designers use),
so both see exactly the same activations.

A granule of rule ``i`` is stored by its support ``[l^i, L^i]`` per state dimension; SS-FBeM
always keeps the core at the midpoint, ``lambda^i = Lambda^i = (l^i + L^i) / 2``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["in_expansion_region", "similarity", "activations"]


def in_expansion_region(z: np.ndarray, lower: np.ndarray, upper: np.ndarray, rho: float):
    """Whether ``z`` lies in the expansion region of each granule, eq. (exp).

    ``E^i_psi = [L^i_psi - rho, l^i_psi + rho]`` in every dimension psi.

    Parameters
    ----------
    z : (n,) point in granulation coordinates.
    lower, upper : (c, n) supports ``l`` and ``L``.
    rho : maximum granule width.

    Returns
    -------
    (c,) bool
    """
    return np.all((z >= upper - rho) & (z <= lower + rho), axis=1)


def similarity(z: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Similarity between ``z`` and each trapezoidal granule, eq. (sss).

    ``S = 1 - 1/(6 n) sum_psi (|z-l| + 2|z-lambda| + 2|z-Lambda| + |z-L|)``, with the core
    ``lambda = Lambda = (l + L)/2``, so the two middle terms are ``4 |z - (l+L)/2|``.

    Returns
    -------
    (c,) float
    """
    n = z.shape[0]
    core = 0.5 * (lower + upper)
    dist = np.abs(z - lower) + 4.0 * np.abs(z - core) + np.abs(z - upper)
    return 1.0 - dist.sum(axis=1) / (6.0 * n)


def activations(z: np.ndarray, lower: np.ndarray, upper: np.ndarray, rho: float):
    """Raw and normalised rule activations of ``z``, eqs. (sss), (exp) and (boundc).

    ``mu^i = S(z, M^i)`` when ``z`` lies in the expansion region ``E^i``, else 0 (and never
    negative); ``mu^ir = mu^i / sum_j mu^j`` when any rule is active, else all zero.

    Returns
    -------
    mu : (c,) raw activations.
    mu_r : (c,) normalised activations (sum to 1 whenever a rule is active).
    """
    s = similarity(z, lower, upper)
    mu = np.where(in_expansion_region(z, lower, upper, rho), np.maximum(s, 0.0), 0.0)
    total = mu.sum()
    mu_r = mu / total if total > 0.0 else mu
    return mu, mu_r
