r"""The pipeline shared by the LMI designers: formulate, solve, certify, then gains.

A subclass states its LMIs (``_build_template``) and how a certified point becomes gains
and which closed-loop facts it claims (:meth:`LMIDesigner.gains`). The base class does the
rest, identically for all:

1. :meth:`~LMIDesigner.formulate` -- validated local models
   (:func:`efuzzy.designers.models.local_models`) -> an
   :class:`~efuzzy.lmi.LMIProblem` from a template built once per shape;
2. ``solver.solve(problem)`` (default ``clarabel-direct``);
3. :func:`efuzzy.lmi.certificate.check` -- eigenvalues of every block at the returned ``y``;
4. gains, then a second, direct check of what they are claimed to do: every claimed
   Lyapunov decrease $G^T P_\mathrm{next} G < P_\mathrm{now}$, recomputed from the released
   gains (the claims include every $A^i + B^i K^i$ with its own $P^i > 0$, so this also
   proves them Schur).

Only a design that passes 3 and 4 carries gains. Step 4 demands a relative decrease and a
distance of the spectral radius from 1 of at least :data:`GAIN_CHECK_TOL`: an LMI point can
pass step 3 by rounding alone when $X$ is tiny (the paper-literal augmented design, whose
eigenvalue 1 no gain moves, can yield a "decrease" at rounding level and a radius of
exactly 1).
"""

from __future__ import annotations

import time
from abc import abstractmethod
from typing import Any

import numpy as np

from .. import registry
from .._validation import check_choice, check_range
from ..designer import Designer
from ..errors import ValidationError
from ..lmi import LMIProblem, LMIStructure, TemplateProblem
from ..lmi.certificate import Certificate, check, closed_loop_check
from ..plant import check_input_limits
from ..solver import DEFAULT_SOLVER, Solver
from ..types import Design, RuleBase, Solution, Status
from .models import AFFINE_MODES, MAX_ENTRY, LocalModels, local_models, requested_rules

__all__ = ["LMIDesigner", "INPUT_MODES", "DEFAULT_SOLVER", "GAIN_CHECK_TOL", "MAX_ZETA"]

INPUT_MODES = ("linear", "total")
#: Smallest relative Lyapunov decrease and distance of the spectral radius from 1 that the
#: direct gain check accepts (far below any genuine design, far above rounding noise).
GAIN_CHECK_TOL = 1e-10
#: Largest input bound ``zeta`` accepted: the scale beyond which states and models are
#: refused as badly scaled (:data:`efuzzy.designers.models.MAX_ENTRY`). ``zeta^2`` enters the
#: problem data; far beyond this it is not finite (or not solvable) and no design could
#: succeed. For no input bound at all, use ``zeta=None``.
MAX_ZETA = MAX_ENTRY


class LMIDesigner(Designer):
    r"""Base of the LMI designers (see the module docstring for the pipeline).

    A subclass implements ``_build_template(n, m, c)`` (its LMIs for ``c`` rules, ``n``
    design states and ``m`` inputs, an :class:`~efuzzy.lmi.TemplateProblem`) and
    :meth:`gains`; the base class formulates, solves, certifies and checks the gains
    identically for all.

    Parameters
    ----------
    zeta : float or None, default 1.5
        Input bound of eq. (LMIxxxx), in ``(0, MAX_ZETA]`` (:data:`MAX_ZETA` is ``1e6``).
        None leaves the input LMIs out (the design then records ``input_bound=False``).
    input_mode : {"linear", "total"}, default "linear"
        ``"linear"`` (the paper): bound $\|K^i x(k)\| \le \zeta$; ``"total"``: bound the
        whole local input $\|K^i x(k) + u_0^i\| \le \zeta$ by designing with
        $\zeta - \|u_0^i\|$.
    affine : {"offset", "augmented", "none"}, default "offset"
        How the affine term $a_0^i$ is handled (:mod:`efuzzy.designers.models`).
    margin : float, default 1e-6
        Strictness, in $[0, 1]$: every LMI block must satisfy $F(y) \succeq \text{margin}\, I$
        by its eigenvalues (solvers are asked for $10\,\text{margin}$).
    reuse : bool, default False
        Before solving, check whether the last certified point for the same rules still
        certifies the new problem (updated models, current state); if so, keep it and skip
        the solve (``extras["reused"]``). Off by default: the paper redesigns every time.

    Notes
    -----
    Actuator limits are not a parameter: the controller asks for
    :meth:`with_input_limits` when the plant or the loop declares them. The variant bounds
    the linear part of each rule's input by
    $\zeta^i = \min_j \min(\text{high}_j - u^i_{0,j},\ u^i_{0,j} - \text{low}_j)$ in
    eq. (LMIxxxx), so that $\|K^i x(k)\|_2 \le \zeta^i$ keeps every entry of the total local input
    $K^i x(k) + u_0^i$ inside its $[\text{low}_j, \text{high}_j]$ (``affine="augmented"``:
    $\|\tilde K^i \tilde x(k)\|_2 \le \min_j \min(\text{high}_j, -\text{low}_j)$), together
    with ``zeta`` and ``input_mode`` when ``zeta`` is given (the tighter bound applies).

    Raises
    ------
    ValidationError
        For a parameter outside the range given above.
    """

    def __init__(
        self,
        zeta: float | None = 1.5,
        input_mode: str = "linear",
        affine: str = "offset",
        margin: float = 1e-6,
        reuse: bool = False,
    ) -> None:
        self.zeta = None if zeta is None else check_range(
            "zeta", zeta, 0.0, MAX_ZETA, low_open=True
        )
        self.input_mode = check_choice("input_mode", input_mode, INPUT_MODES)
        self.affine = check_choice("affine", affine, AFFINE_MODES)
        self.margin = check_range("margin", margin, 0.0, 1.0)
        self.reuse = bool(reuse)
        self._input_limits: np.ndarray | None = None
        self._templates: dict[tuple, TemplateProblem] = {}
        self._solvers: dict[str, Solver] = {}
        self._last: dict[tuple[int, ...], tuple[LMIStructure, Solution]] = {}

    # ------------------------------------------------------------ subclass API
    @abstractmethod
    def _build_template(self, n: int, m: int, c: int) -> TemplateProblem:
        """The problem shape for ``c`` rules, ``n`` design states and ``m`` inputs."""

    def _data(self, models: LocalModels, zeta2: np.ndarray) -> dict[str, np.ndarray]:
        """The template's global data arrays (see :meth:`_data_layout`)."""
        data = {"A": models.A, "B": models.B, "x": models.x[:, None]}
        if self.bounds_input:
            data["z2"] = zeta2[:, None, None]
        return data

    def _data_layout(self, n: int, m: int, c: int) -> list[tuple[str, tuple[int, ...]]]:
        """Global data of every LMI designer: ``A, B`` per rule, ``x``, ``zeta^2`` per rule."""
        layout = [("A", (c, n, n)), ("B", (c, n, m)), ("x", (n, 1))]
        if self.bounds_input:
            layout.append(("z2", (c, 1, 1)))
        return layout

    @abstractmethod
    def gains(
        self, problem: LMIProblem, y: np.ndarray, models: LocalModels
    ) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
        """The gains of a certified point ``y`` of ``problem`` and what they are claimed to do.

        Parameters
        ----------
        problem : LMIProblem
            The problem :meth:`formulate` built.
        y : numpy.ndarray
            A point that passed :func:`efuzzy.lmi.certificate.check` for it.
        models : LocalModels
            The design data (``problem.meta["models"]``).

        Returns
        -------
        tuple
            Gains ``(c, m, nd)`` in design coordinates; the claims ``{"G", "P_now",
            "P_next"}``, stacks of closed-loop matrices and Lyapunov matrices for which
            ``G^T P_next G < P_now`` is claimed (checked by :meth:`design`); the Lyapunov
            matrices ``P`` of the rules.
        """

    def _models(self, rule_base: RuleBase, x: Any, rules: Any) -> LocalModels:
        """The rules the LMIs are written for (``CommonP(scope="all")`` widens them)."""
        return local_models(rule_base, x, rules, self.affine)

    @property
    def bounds_input(self) -> bool:
        """Whether the design carries the input LMIs of eq. (LMIxxxx) (``zeta`` or limits)."""
        return self.zeta is not None or self._input_limits is not None

    @property
    def input_limits(self) -> np.ndarray | None:
        """The actuator box this designer bounds the total input to (None: none)."""
        return None if self._input_limits is None else self._input_limits.copy()

    def relaxed(self) -> LMIDesigner | None:
        """The same designer without the input LMIs (``zeta=None``, no limits): the
        controller's fallback when a rule has no gains yet and the bounded design failed;
        None when there is no input bound to drop."""
        return self.clone(zeta=None) if self.bounds_input else None

    def with_input_limits(self, limits: Any) -> LMIDesigner:
        """The same designer bounding every rule's total local input to the box ``limits``
        (``(m, 2)``, see the class docstring). The limits are not a constructor parameter:
        :meth:`clone` and :meth:`relaxed` drop them."""
        bounded = self.clone()
        bounded._input_limits = check_input_limits("limits", limits)
        return bounded

    # ------------------------------------------------------------- pipeline
    def _template(self, n: int, m: int, c: int) -> TemplateProblem:
        key = (n, m, c)
        tp = self._templates.get(key)
        if tp is None:
            tp = self._templates[key] = self._build_template(n, m, c)
        return tp

    def _zeta_linear(self, models: LocalModels) -> np.ndarray:
        """Bound on the linear part of each rule's input: ``zeta`` or ``zeta - ||u0^i||``,
        and the room the input limits leave around ``u0^i`` (the class docstring)."""
        c = models.n_rules
        if self.zeta is None:
            bound = np.full(c, np.inf)
        elif self.input_mode == "total" and not models.augmented:
            bound = self.zeta - np.linalg.norm(models.u0, axis=1)
        else:
            bound = np.full(c, self.zeta)
        limits = self._input_limits
        if limits is None:
            return bound
        if limits.shape[0] != models.n_inputs:
            raise ValidationError(
                f"input_limits give {limits.shape[0]} (low, high) pairs for a model with "
                f"{models.n_inputs} inputs")
        low, high = limits[:, 0], limits[:, 1]
        if models.augmented:  # K~ x~ is the whole input: a ball around 0 inside the box
            box = np.full(c, min(float(high.min()), float(-low.max())))
        else:
            box = np.minimum(high - models.u0, models.u0 - low).min(axis=1)
        return np.minimum(bound, box)

    def formulate(self, rule_base: RuleBase, x: np.ndarray, rules: np.ndarray) -> LMIProblem:
        """The LMI problem for ``rules`` of ``rule_base`` at state ``x``.

        Its ``meta`` holds ``"models"`` (the :class:`~efuzzy.designers.models.LocalModels`
        designed for) and ``"zeta_linear"`` (per rule, the bound on ``||K^i x||`` the input
        LMIs impose: ``zeta``, ``zeta - ||u0^i||`` in ``"total"`` mode, ``inf`` without a
        bound).

        Raises
        ------
        ValidationError
            If the rules or their models cannot be designed for (see
            :func:`efuzzy.designers.models.local_models`).
        """
        models = self._models(rule_base, x, rules)
        zeta_lin = self._zeta_linear(models)
        zeta2 = np.where(zeta_lin > 0, zeta_lin, 0.0) ** 2
        tp = self._template(models.n_design, models.n_inputs, models.n_rules)
        return tp.problem(
            self._data(models, zeta2), margin=self.margin,
            meta={"models": models, "zeta_linear": zeta_lin},
        )

    def _solver(self, solver: Solver | str | None) -> Solver:
        if isinstance(solver, Solver):
            return solver
        name = DEFAULT_SOLVER if solver is None else solver
        if not isinstance(name, str):
            raise ValidationError(
                f"solver must be a Solver instance, a registry name or None, got {solver!r}"
            )
        inst = self._solvers.get(name)
        if inst is None:
            inst = self._solvers[name] = registry.make("solver", name)
        return inst

    def _reused(
        self, problem: LMIProblem, rules: tuple[int, ...]
    ) -> tuple[Solution, Certificate] | None:
        """The last certified point for ``rules`` and its certificate, if it certifies
        ``problem`` too."""
        last = self._last.get(rules) if self.reuse else None
        if last is None or last[0] is not problem.structure:
            return None
        cert = check(problem, last[1].y)
        if not cert.ok:
            return None
        sol = Solution(Status.OPTIMAL, last[1].y, last[1].solver, "reused", 0.0, 0,
                       "the previous certified point still certifies")
        return sol, cert

    def design(
        self,
        rule_base: RuleBase,
        x: np.ndarray,
        rules: np.ndarray,
        solver: Solver | str | None = None,
    ) -> Design:
        """Design certified gains for ``rules`` at ``x`` (see the module docstring).

        Never raises for bad data: no rule, a non-finite or badly scaled model, an infeasible
        or uncertifiable LMI all return a :class:`~efuzzy.types.Design` without gains and
        with the reason in ``message``.
        """
        t0 = time.perf_counter()
        backend = self._solver(solver)
        try:
            problem = self.formulate(rule_base, x, rules)
        except ValidationError as exc:
            return Design(requested_rules(rules), Status.ERROR, False, message=str(exc))
        models: LocalModels = problem.meta["models"]
        zeta_lin = problem.meta["zeta_linear"]
        common = {"rules": models.rules}
        if (zeta_lin <= 0).any():
            bad = [models.rules[i] for i in np.flatnonzero(zeta_lin <= 0)]
            why = "||u0|| >= zeta (input_mode='total')"
            if self._input_limits is not None:
                why = (f"{why} or u0 on or outside the input limits "
                       f"{self._input_limits.tolist()}")
            return Design(
                **common, status=Status.INFEASIBLE, certified=False,
                message=f"zeta={self.zeta} cannot bound the total input of rule(s) {bad}: {why}",
            )
        reused = self._reused(problem, models.rules)
        sol, cert = reused if reused is not None else (backend.solve(problem), None)
        common.update(solve_time=sol.solve_time, solver=sol.solver)
        if not sol.status.has_solution:
            return Design(
                **common, status=sol.status, certified=False,
                message=f"{sol.solver}: {sol.status.value} ({sol.native_status})"
                + (f": {sol.message}" if sol.message else ""),
            )
        cert = cert or check(problem, sol.y)
        if not cert.ok:
            return Design(
                **common, status=sol.status, certified=False, margin=cert.worst,
                message=f"{sol.solver}: certificate rejected the solution: {cert.message}",
            )
        k_design, claims, lyap = self.gains(problem, sol.y, models)
        # every claim set contains each (A^i + B^i K^i, P^i, P^i) with P^i = (X^i)^-1 > 0
        # (X^i is a certified diagonal block), so a decrease on all claims also proves each
        # released local closed loop Schur
        decreases, radius = closed_loop_check(
            claims["G"], claims["P_now"], claims["P_next"], GAIN_CHECK_TOL
        )
        decrease = float(decreases.min())
        extras = {
            "claims": claims, "P": lyap, "y": sol.y, "lyapunov_margin": decrease,
            "zeta_linear": zeta_lin, "iterations": sol.iterations, "models": models,
        }
        if not (decrease > GAIN_CHECK_TOL and radius < 1.0 - GAIN_CHECK_TOL):
            return Design(
                **common, status=sol.status, certified=False, margin=cert.worst,
                message=(
                    "gain check failed after a certified LMI solution (numerically "
                    f"ill-conditioned X?): claimed Lyapunov decrease {decrease:.3e}, "
                    f"spectral radius {radius:.12f} (both must clear {GAIN_CHECK_TOL:g})"
                ),
                extras=extras,
            )
        if models.augmented:
            u0, k = k_design[:, :, 0], k_design[:, :, 1:]
        else:
            u0, k = models.u0, k_design
        extras["design_time"] = time.perf_counter() - t0
        extras["reused"] = reused is not None
        if self.reuse:
            self._last[models.rules] = (problem.structure, sol)
        return Design(
            **common, status=sol.status, certified=True, K=k, u0=u0, margin=cert.worst,
            input_bound=self.bounds_input, extras=extras,
        )
