r"""Quadratic stability with one common $P$: the Tanaka-Wang PDC conditions, relaxed form.

Find $X = P^{-1} > 0$ and $M^i$ (gains $K^i = M^i X^{-1}$) with, writing
$H^{ij} = \left((A^i X + B^i M^j) + (A^j X + B^j M^i)\right) / 2$,

.. math::

    \begin{bmatrix} X & -H^{iiT} \\ -H^{ii} & X \end{bmatrix} > 0
    \quad \text{for every rule } i,
    \qquad
    \begin{bmatrix} X & -H^{ijT} \\ -H^{ij} & X \end{bmatrix} > 0
    \quad \text{for every pair } i < j,

i.e. $G^{iiT} P G^{ii} < P$ and
$\left(\tfrac{G^{ij} + G^{ji}}{2}\right)^T P \left(\tfrac{G^{ij} + G^{ji}}{2}\right) < P$: the
common quadratic $V = x^T P x$ decreases along the PDC closed loop of the model for every
membership mix of the rules included (Tanaka & Wang's relaxed discrete-time theorem).
Bounded input (LMIxxxx):

.. math::

    \begin{bmatrix} 1 & x^T \\ x & X \end{bmatrix} > 0, \quad
    \begin{bmatrix} X & M^{iT} \\ M^i & \zeta^2 I \end{bmatrix} > 0.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from .._validation import check_choice
from ..lmi import Binding, LMIProblem, TemplateProblem
from ..types import RuleBase
from ._blocks import family, names
from .lmi_designer import LMIDesigner
from .models import LocalModels, local_models

__all__ = ["CommonP"]

SCOPES = ("active", "all")


class CommonP(LMIDesigner):
    r"""One common Lyapunov matrix for the rules designed (Tanaka-Wang relaxed PDC).

    The parameters shared by every LMI designer (``zeta``, ``input_mode``, ``affine``,
    ``margin``, ``reuse``) are those of :class:`LMIDesigner`, described there.

    Parameters
    ----------
    scope : {"active", "all"}
        Write the conditions for the rules asked for (the active ones) or for every rule of
        the rule base; with ``"all"`` every rule's gain is redesigned and the
        :class:`~efuzzy.types.Design` lists all rules.
    """

    def __init__(
        self,
        zeta: float | None = 1.5,
        input_mode: str = "linear",
        affine: str = "offset",
        margin: float = 1e-6,
        reuse: bool = False,
        scope: str = "active",
    ) -> None:
        super().__init__(
            zeta=zeta, input_mode=input_mode, affine=affine, margin=margin, reuse=reuse
        )
        self.scope = check_choice("scope", scope, SCOPES)

    def _models(self, rule_base: RuleBase, x: Any, rules: Any) -> LocalModels:
        if self.scope == "all" and isinstance(rule_base, RuleBase) and np.size(rules) > 0:
            rules = np.arange(rule_base.n_rules)
        return local_models(rule_base, x, rules, self.affine)

    @staticmethod
    def _pairs(c: int) -> np.ndarray:
        """``(i, i)`` for every rule, then ``(i, j)`` for ``i < j``."""
        diag = [(i, i) for i in range(c)]
        upper = [(i, j) for i in range(c) for j in range(i + 1, c)]
        return np.array(diag + upper, dtype=np.intp).reshape(-1, 2)

    def _build_template(self, n: int, m: int, c: int) -> TemplateProblem:
        variables = [("X", "sym", (n, n))] + [(f"M{i}", "full", (m, n)) for i in range(c)]
        pairs = self._pairs(c)
        bindings = [Binding(
            family("pdc", n, m),
            [{"X": "X", "Mi": f"M{i}", "Mj": f"M{j}"} for i, j in pairs],
            [{"Ai": ("A", i), "Bi": ("B", i), "Aj": ("A", j), "Bj": ("B", j)} for i, j in pairs],
            [f"PDC[{i},{j}]" for i, j in pairs],
        )]
        if self.bounds_input:
            bindings += [
                Binding(family("state", n, m), [{"X": "X"}], [{"x": ("x", None)}],
                        ["LMIxxxx.state"]),
                Binding(family("input", n, m), [{"X": "X", "Q": f"M{i}"} for i in range(c)],
                        [{"z2": ("z2", i)} for i in range(c)],
                        [f"LMIxxxx.input[{i}]" for i in range(c)]),
            ]
        key = ("common-p", n, m, c, self.bounds_input)
        return TemplateProblem(variables, self._data_layout(n, m, c), bindings, key=key)

    def gains(
        self, problem: LMIProblem, y: np.ndarray, models: LocalModels
    ) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
        c, st = models.n_rules, problem.structure
        P = np.linalg.inv(y[st.gather_index(("X",))][0])
        M = y[st.gather_index(names("M", c))]
        K = M @ P
        i, j = self._pairs(c).T
        G = 0.5 * (models.A[i] + models.B[i] @ K[j] + models.A[j] + models.B[j] @ K[i])
        Ps = np.broadcast_to(P, G.shape)
        return K, {"G": G, "P_now": Ps, "P_next": Ps}, np.broadcast_to(P, (c,) + P.shape)

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict[str, Any]]:
        yield {}
        yield {"scope": "all", "zeta": None}
