r"""The more general fuzzy-Lyapunov result the paper quotes from Feng, eq. (LMI2).

For the active rules find $X^i > 0$ and matrices $Z^j, Q^j$ with, for all $i, j, k$,

.. math::

    \begin{bmatrix} X^i - Z^{jT} - Z^j & Z^{jT} A^{iT} + Q^{jT} B^{iT} \\
                    A^i Z^j + B^i Q^j & -X^k \end{bmatrix} < 0
    \qquad \text{(LMI2)}

and gains $K^j = Q^j (Z^j)^{-1}$ (gainmatrices). Since
$Z^T (X^i)^{-1} Z \ge Z + Z^T - X^i$, (LMI2) implies $(G^{ij})^T P^k G^{ij} < P^i$ for
$G^{ij} = A^i + B^i K^j$ and $P = X^{-1}$: the fuzzy Lyapunov function (flf) decreases on
every vertex $(i, j) \to k$ of the blended closed loop, which is what this designer claims.
Input bound (LMIxxxx) with the slack $Z$:

.. math::

    \begin{bmatrix} 1 & x^T \\ x & X^i \end{bmatrix} > 0, \quad
    \begin{bmatrix} Z^j + Z^{jT} - X^i & Q^{jT} \\ Q^j & \zeta^2 I \end{bmatrix} > 0
    \quad \text{for all } i, j,

which give $\|K^j x(k)\| \le \zeta$ (see :mod:`efuzzy.designers._blocks`).
"""

from __future__ import annotations

from collections.abc import Iterator
from itertools import product
from typing import Any

import numpy as np

from ..lmi import Binding, LMIProblem, TemplateProblem
from ._blocks import family, names
from .lmi_designer import LMIDesigner
from .models import LocalModels

__all__ = ["FengRelaxed"]


class FengRelaxed(LMIDesigner):
    r"""Eq. (LMI2) with slack matrices $Z^j$ and gains $K^j = Q^j (Z^j)^{-1}$.

    The parameters shared by every LMI designer (``zeta``, ``input_mode``, ``affine``,
    ``margin``, ``reuse``) are those of :class:`LMIDesigner`, described there.
    """

    def _build_template(self, n: int, m: int, c: int) -> TemplateProblem:
        variables = [(f"X{i}", "sym", (n, n)) for i in range(c)]
        variables += [(f"Z{i}", "full", (n, n)) for i in range(c)]
        variables += [(f"Q{i}", "full", (m, n)) for i in range(c)]
        triples = list(product(range(c), repeat=3))
        bindings = [Binding(
            family("feng", n, m),
            [{"Xi": f"X{i}", "Z": f"Z{j}", "Q": f"Q{j}", "Xk": f"X{k}"} for i, j, k in triples],
            [{"A": ("A", i), "B": ("B", i)} for i, _, _ in triples],
            [f"LMI2[{i},{j},{k}]" for i, j, k in triples],
        )]
        if self.bounds_input:
            pairs = list(product(range(c), repeat=2))
            bindings += [
                Binding(family("state", n, m), [{"X": f"X{i}"} for i in range(c)],
                        [{"x": ("x", None)}] * c, [f"LMIxxxx.state[{i}]" for i in range(c)]),
                Binding(family("input_feng", n, m),
                        [{"X": f"X{i}", "Z": f"Z{j}", "Q": f"Q{j}"} for i, j in pairs],
                        [{"z2": ("z2", j)} for _, j in pairs],
                        [f"LMIxxxx.input[{i},{j}]" for i, j in pairs]),
            ]
        key = ("feng-relaxed", n, m, c, self.bounds_input)
        return TemplateProblem(variables, self._data_layout(n, m, c), bindings, key=key)

    def gains(
        self, problem: LMIProblem, y: np.ndarray, models: LocalModels
    ) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
        c, st = models.n_rules, problem.structure
        X = y[st.gather_index(names("X", c))]
        Z = y[st.gather_index(names("Z", c))]
        Q = y[st.gather_index(names("Q", c))]
        K = Q @ np.linalg.inv(Z)
        P = np.linalg.inv(X)
        i, j, k = np.array(list(product(range(c), repeat=3))).T
        G = models.A[i] + models.B[i] @ K[j]
        return K, {"G": G, "P_now": P[i], "P_next": P[k]}, P

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict[str, Any]]:
        yield {}
        yield {"zeta": None}
