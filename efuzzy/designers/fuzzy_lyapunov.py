r"""The paper's Theorem: fuzzy-Lyapunov LMIs, eq. (LMI1), with bounded input, eq. (LMIxxxx).

For the active rules $i, j = 1, \dots, \mathfrak{x}$ find $X^i = (P^i)^{-1} > 0$ and $Q^j$
with

.. math::

    \begin{bmatrix} -X^i & X^i A^{iT} + Q^{jT} B^{iT} \\
                    A^i X^i + B^i Q^j & -X^i \end{bmatrix} < 0
    \qquad \text{(LMI1)}

.. math::

    \begin{bmatrix} 1 & x(k)^T \\ x(k) & X^i \end{bmatrix} > 0, \quad
    \begin{bmatrix} X^i & Q^{jT} \\ Q^j & \zeta^2 I \end{bmatrix} > 0
    \qquad \text{(LMIxxxx)}

The paper's gain $K^i = Q^j P^i$ (gainsquare) mixes the indices. efuzzy uses

.. math::

    K^i = Q^i (X^i)^{-1},

for which the $(i, i)$ block of (LMI1) is, by a Schur complement, exactly
$(A^i + B^i K^i)^T P^i (A^i + B^i K^i) < P^i$: each local closed loop is Schur with its own
Lyapunov matrix, and with (LMIxxxx) at $(i, i)$, $\|K^i x(k)\| \le \zeta$ at the design state.
The $i \ne j$ blocks constrain $A^i + B^i Q^j (X^i)^{-1}$, a matrix no PDC law applies; they
are kept (``pairs="all"``, the paper as written) but certify nothing about the blended loop
$\sum_{i,j} \mu^i \mu^j (A^i + B^i K^j)$ (the LMI notes of the documentation, section 3).
``pairs="diagonal"`` keeps only the $(i, i)$ blocks, which are all the certificate relies on.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from .._validation import check_choice
from ..lmi import Binding, LMIProblem, TemplateProblem
from ._blocks import family, names
from .lmi_designer import LMIDesigner
from .models import LocalModels

__all__ = ["FuzzyLyapunov"]

PAIRS = ("all", "diagonal")


class FuzzyLyapunov(LMIDesigner):
    r"""The paper's Theorem, eqs. (LMI1) and (LMIxxxx), with $K^i = Q^i (X^i)^{-1}$.

    The parameters shared by every LMI designer (``zeta``, ``input_mode``, ``affine``,
    ``margin``, ``reuse``) are those of :class:`LMIDesigner`, described there.

    Parameters
    ----------
    pairs : {"all", "diagonal"}
        Index pairs $(i, j)$ of (LMI1) and of the second (LMIxxxx) block: every
        combination (the paper) or $i = j$ only.
    """

    def __init__(
        self,
        zeta: float | None = 1.5,
        input_mode: str = "linear",
        affine: str = "offset",
        margin: float = 1e-6,
        reuse: bool = False,
        pairs: str = "all",
    ) -> None:
        super().__init__(
            zeta=zeta, input_mode=input_mode, affine=affine, margin=margin, reuse=reuse
        )
        self.pairs = check_choice("pairs", pairs, PAIRS)

    def _pairs(self, c: int) -> np.ndarray:
        if self.pairs == "diagonal":
            return np.stack([np.arange(c)] * 2, axis=1)
        return np.array([(i, j) for i in range(c) for j in range(c)]).reshape(-1, 2)

    def _build_template(self, n: int, m: int, c: int) -> TemplateProblem:
        variables = [(f"X{i}", "sym", (n, n)) for i in range(c)]
        variables += [(f"Q{i}", "full", (m, n)) for i in range(c)]
        pairs = self._pairs(c)
        bind = [{"X": f"X{i}", "Q": f"Q{j}"} for i, j in pairs]
        bindings = [Binding(
            family("lyapunov", n, m), bind,
            [{"A": ("A", i), "B": ("B", i)} for i, _ in pairs],
            [f"LMI1[{i},{j}]" for i, j in pairs],
        )]
        if self.bounds_input:
            bindings += [
                Binding(family("state", n, m), [{"X": f"X{i}"} for i in range(c)],
                        [{"x": ("x", None)}] * c, [f"LMIxxxx.state[{i}]" for i in range(c)]),
                Binding(family("input", n, m), bind, [{"z2": ("z2", j)} for _, j in pairs],
                        [f"LMIxxxx.input[{i},{j}]" for i, j in pairs]),
            ]
        key = ("fuzzy-lyapunov", n, m, c, self.pairs, self.bounds_input)
        return TemplateProblem(variables, self._data_layout(n, m, c), bindings, key=key)

    def gains(
        self, problem: LMIProblem, y: np.ndarray, models: LocalModels
    ) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
        c, st = models.n_rules, problem.structure
        X = y[st.gather_index(names("X", c))]
        Q = y[st.gather_index(names("Q", c))]
        P = np.linalg.inv(X)
        K = Q @ P
        G = models.A + models.B @ K
        return K, {"G": G, "P_now": P, "P_next": P}, P

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict[str, Any]]:
        yield {}
        yield {"zeta": None, "pairs": "diagonal"}
        yield {"input_mode": "total", "affine": "none"}
