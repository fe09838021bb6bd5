r"""The evolving PDC controller: per-rule certified gains, redesigned online (section 3).

Parallel distributed compensation, eq. (controlest):

.. math::

    u(k) = \sum_i \mu^{ir}(x(k)) \left( K^i x(k) + u_0^i \right)

Gains live per rule. At every control step the rules active at ``x(k)`` are redesigned jointly
whenever one of their local models changed since their last certified design (or has never had
gains); inactive rules keep theirs, as the paper says. Only a certified
:class:`~efuzzy.types.Design` ever writes gains.

When the design fails, :attr:`PDCController.fallback` decides what happens:

``"keep"``
    keep every rule's previous certified gains; a rule that never had gains contributes
    nothing ($K = 0$, $u_0 = 0$, its activation still counted) -- the plain rule of the paper.
``"withhold"``
    as ``"keep"``, but rules without gains are left out of the PDC sum and the activations
    of the remaining rules are renormalised (no rule without a certified gain acts at all).
``"relax"`` (default)
    if an active rule has no gains yet, redesign the same rules with the designer's
    :meth:`~efuzzy.designer.Designer.relaxed` variant (*without* the input-bound LMIs);
    gains certified that way are applied and the step is recorded with
    ``input_bound=False``. If that fails too, or the designer has no relaxed variant, behave
    as ``"withhold"``.

Input limits (``input_limits``, an ``(m, 2)`` array of ``(low, high)``): the design is asked
to keep each rule's total local input ``K^i x(k) + u0^i`` inside the box
(:meth:`~efuzzy.designer.Designer.with_input_limits`; a designer that cannot is used as it
is). Clipping the blended input to the box is the caller's job
(:class:`~efuzzy.online.OnlineController`).

Deadline (``deadline``, seconds): the time allowed for one step's design, the relaxed retry
included. It is handed to a solver that declares the ``"time_limit"`` capability as its
per-call limit (:meth:`~efuzzy.solver.Solver.time_limited`) and checked around the whole
design: a design that returns after the deadline is discarded even if certified (status
``"failed"``, ``deadline_missed=True``), so the rules keep their last certified gains and a
rule without gains contributes what the fallback gives it. A late design is never applied.

When no rule is active at ``x(k)`` (the state is in unexplored space), ``unexplored``
decides: ``"nearest"`` (default) designs for and applies the most similar rule with
$\mu = 1$ -- the paper creates a rule at $x(k)$ with $\mu^{c+1} = 1$ and, with inherited
initial models, that rule's model *is* the nearest rule's -- while ``"zero"`` applies
$u = 0$ until a rule covers the state.

Tracking a reference $r(k)$ in absolute coordinates (``target = (r(k), r(k+1))`` in
:meth:`PDCController.update` and :meth:`PDCController.control`): the rules are those acting
at $x(k)$, the gains act on the tracking error and each rule adds a feedforward
($B^{i+}$ is the pseudo-inverse of $B^i$),

.. math::

    u(k) = \sum_i \mu^{ir}(x(k)) \left( K^i (x(k) - r(k)) + u_0^i
           + B^{i+} (r(k+1) - A^i r(k)) \right),

which with $u_0^i = -B^{i+} a_0^i$ is $B^{i+} (r(k+1) - a_0^i - A^i r(k))$: each local model
maps $r(k)$ to $r(k+1)$ (where $B^i$ can reach it), so the local error dynamics are
$e(k+1) = (A^i + B^i K^i) e(k)$, the loop the gains were certified for. With $r = 0$ this is
the regulation law above.
"""

from __future__ import annotations

import time
from contextlib import nullcontext
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._validation import check_choice, check_range
from .designer import Designer
from .errors import StateError, ValidationError
from .law import FALLBACKS, UNEXPLORED, acting_rules, pdc_input
from .plant import check_input_limits
from .registry import make
from .solver import DEFAULT_SOLVER, TIME_LIMIT, Solver
from .state import StateReader
from .types import Design, RuleBase

__all__ = ["PDCController", "StepDesign", "FALLBACKS", "UNEXPLORED"]



@dataclass(frozen=True)
class StepDesign:
    """What the controller did about design at one step (one trajectory row's worth).

    ``status`` is ``"unchanged"`` (no active model changed), ``"no-active-rule"``,
    ``"certified"``, ``"relaxed"`` (certified without the input LMIs) or ``"failed"`` (no new
    gains; the fallback acted). ``deadline_missed``: the design overran the deadline and was
    discarded (status ``"failed"``).
    """

    status: str
    n_designed: int = 0
    margin: float = float("nan")
    solve_time: float = 0.0
    input_bound: bool = False
    message: str = ""
    deadline_missed: bool = False

    @property
    def attempted(self) -> bool:
        return self.status in ("certified", "relaxed", "failed")

    @property
    def certified(self) -> bool:
        return self.status in ("certified", "relaxed")


class PDCController:
    """Per-rule gain store and online redesign policy.

    Parameters
    ----------
    designer : the designer; it sees only rule-base snapshots.
    solver : the SDP solver handed to the designer (None: the designer's default; with a
        ``deadline`` and a designer that needs a solver, the default solver is made here so
        that the deadline reaches it).
    fallback, unexplored : see module docstring.
    input_limits : (m, 2) array of per-input ``(low, high)``, or None (module docstring).
    deadline : float > 0 or None
        Seconds allowed for one step's design (module docstring).
    """

    def __init__(
        self,
        designer: Designer,
        solver: Solver | None = None,
        fallback: str = "relax",
        unexplored: str = "nearest",
        *,
        input_limits: Any = None,
        deadline: float | None = None,
    ) -> None:
        if not isinstance(designer, Designer):
            raise ValidationError(
                f"designer must be an efuzzy Designer, got {type(designer).__name__}")
        if solver is not None and not isinstance(solver, Solver):
            raise ValidationError(
                f"solver must be an efuzzy Solver or None, got {type(solver).__name__}")
        self.fallback = check_choice("fallback", fallback, FALLBACKS)
        self.unexplored = check_choice("unexplored", unexplored, UNEXPLORED)
        self.input_limits = None if input_limits is None else check_input_limits(
            "input_limits", input_limits)
        self.deadline = None if deadline is None else check_range(
            "deadline", deadline, 0.0, low_open=True)
        if solver is None and self.deadline is not None:
            # the time limit is set on the solver handed to the designer: the designer's own
            # default is made here so that it receives one (a designer without an SDP ignores it)
            solver = make("solver", DEFAULT_SOLVER)
        self.designer = designer
        self.solver = solver
        self._variants: dict[str, tuple[Designer, Designer | None]] = {}
        self._n = self._m = 0
        self._K = np.zeros((0, 0, 0))
        self._u0 = np.zeros((0, 0))
        self._rev = np.zeros(0, dtype=np.int64)
        self._margin = np.zeros(0)
        self._bound = np.zeros(0, dtype=bool)

    # ---------------------------------------------------------------- storage
    def _ensure(self, rb: RuleBase) -> None:
        c, n, m = rb.n_rules, rb.n_states, rb.n_inputs
        if (n, m) != (self._n, self._m):
            self._allocate(n, m, 0)
        old = self._rev.shape[0]
        if c > old:
            self._grow(max(c, 2 * old, 16))

    def _allocate(self, n: int, m: int, rows: int) -> None:
        """Storage for ``rows`` rules of ``n`` states and ``m`` inputs, none with gains."""
        self._n, self._m = n, m
        self._K = np.zeros((rows, m, n))
        self._u0 = np.zeros((rows, m))
        self._rev = np.full(rows, -1, dtype=np.int64)
        self._margin = np.full(rows, np.nan)
        self._bound = np.zeros(rows, dtype=bool)

    def _grow(self, cap: int) -> None:
        old = self._rev.shape[0]
        kept = (self._K, self._u0, self._rev, self._margin, self._bound)
        self._allocate(self._n, self._m, cap)
        for new, value in zip((self._K, self._u0, self._rev, self._margin, self._bound), kept,
                              strict=True):
            new[:old] = value

    def has_gains(self, rules: np.ndarray) -> np.ndarray:
        """Whether each of ``rules`` holds certified gains."""
        return self._rev[rules] >= 0

    def gains(self, rule: int) -> tuple[np.ndarray, np.ndarray] | None:
        """``(K^i, u0^i)`` of a rule, or None if it never had certified gains."""
        if rule >= self._rev.shape[0] or self._rev[rule] < 0:
            return None
        return self._K[rule].copy(), self._u0[rule].copy()

    def certificate(self, rule: int) -> tuple[int, float, bool] | None:
        """``(revision, margin, input_bound)`` of a rule's certified gains: the model
        revision they were designed for, the certificate margin of that design and whether
        it certified the input bound; None if the rule never had certified gains."""
        if rule >= self._rev.shape[0] or self._rev[rule] < 0:
            return None
        return int(self._rev[rule]), float(self._margin[rule]), bool(self._bound[rule])

    def _store(self, design: Design, rb: RuleBase) -> None:
        idx = np.asarray(design.rules, dtype=np.intp)
        self._K[idx] = design.K
        self._u0[idx] = design.u0
        self._rev[idx] = rb.revision[idx]
        self._margin[idx] = design.margin
        self._bound[idx] = design.input_bound

    # ----------------------------------------------------------------- design
    def _variant(self, kind: str) -> Designer | None:
        """The designer for this controller's limits (``"bounded"``) or its relaxed variant
        (``"relaxed"``), made once per :attr:`designer` (which may be replaced)."""
        cached = self._variants.get(kind)
        if cached is not None and cached[0] is self.designer:
            return cached[1]
        if kind == "bounded":
            limited = (None if self.input_limits is None
                       else self.designer.with_input_limits(self.input_limits))
            variant: Designer | None = self.designer if limited is None else limited
        else:
            variant = self._variant("bounded").relaxed()
        self._variants[kind] = (self.designer, variant)
        return variant

    def _design(self, designer: Designer, rb: RuleBase, x: np.ndarray, rules: np.ndarray,
                budget: float | None) -> Design:
        """One design, with the solver limited to ``budget`` seconds when it can be."""
        solver = self.solver
        limit = (solver.time_limited(budget) if budget is not None and solver is not None
                 and TIME_LIMIT in solver.capabilities else nullcontext())
        with limit:
            return designer.design(rb, x, rules, solver)

    def _weights(self, rb: RuleBase, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rules acting at ``x`` and their weights ``mu^ir`` (nearest rule if none active)."""
        return acting_rules(rb, x, self.unexplored)

    def update(
        self, rb: RuleBase, x: np.ndarray, target: tuple[np.ndarray, np.ndarray] | None = None
    ) -> StepDesign:
        """Redesign the rules acting at ``x`` if any of their models changed.

        With ``target = (r(k), r(k+1))`` the design state of eq. (LMIxxxx) is the tracking
        error ``x - r(k)`` (see the module docstring).
        """
        self._ensure(rb)
        active, _ = self._weights(rb, x)
        xd = x if target is None else x - target[0]
        if active.size == 0:
            return StepDesign("no-active-rule")
        if np.all(self._rev[active] == rb.revision[active]):
            return StepDesign("unchanged")
        deadline = self.deadline
        t0 = time.perf_counter()
        design = self._design(self._variant("bounded"), rb, xd, active, deadline)
        if design.certified and not self._late(t0):
            self._store(design, rb)
            return StepDesign(
                "certified", active.size, design.margin, design.solve_time,
                design.input_bound, design.message,
            )
        spent = design.solve_time
        if (self.fallback == "relax" and not design.certified
                and not np.all(self.has_gains(active)) and not self._late(t0)):
            relaxed = self._variant("relaxed")
            if relaxed is not None:
                budget = None if deadline is None else deadline - (time.perf_counter() - t0)
                second = self._design(relaxed, rb, xd, active, budget)
                spent += second.solve_time
                if second.certified and not self._late(t0):
                    self._store(second, rb)
                    return StepDesign(
                        "relaxed", active.size, second.margin, spent, False,
                        f"{design.message}; relaxed: {second.message}",
                    )
        if self._late(t0):
            elapsed = time.perf_counter() - t0
            return StepDesign(
                "failed", active.size, design.margin, spent, False,
                f"deadline missed: the design took {elapsed:.3g} s > deadline {deadline:g} s; "
                "its result is discarded" + (f" ({design.message})" if design.message else ""),
                deadline_missed=True,
            )
        return StepDesign("failed", active.size, design.margin, spent, False, design.message)

    def _late(self, t0: float) -> bool:
        """Whether the design started at ``t0`` has overrun the deadline."""
        return self.deadline is not None and time.perf_counter() - t0 > self.deadline

    # ---------------------------------------------------------------- control
    def control(
        self, rb: RuleBase, x: np.ndarray, target: tuple[np.ndarray, np.ndarray] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """PDC input, eq. (controlest): ``(u, K-part of u)`` at state ``x``.

        With ``target = (r(k), r(k+1))``: the tracking law of the module docstring.
        """
        self._ensure(rb)
        return pdc_input(rb, x, self._K, self._u0, self._rev, self._m, self.fallback,
                         self.unexplored, target)

    # ----------------------------------------------------------------- saving
    def state_dict(self) -> dict[str, Any]:
        """The certified gains, for saving: ``n``, ``m`` and the arrays ``K`` (r, m, n),
        ``u0`` (r, m), ``revision`` (r,) (-1: no gains), ``margin`` (r,) and
        ``input_bound`` (r,) of the first ``r`` rules (up to the last one with gains).

        Raises
        ------
        StateError
            A rule's certified gains have no finite, non-negative certificate margin (the
            designer reported none): such gains cannot be saved as certified.
        """
        has = np.flatnonzero(self._rev >= 0)
        rows = int(has[-1]) + 1 if has.size else 0
        bad = has[~(np.isfinite(self._margin[has]) & (self._margin[has] >= 0.0))]
        if bad.size:
            raise StateError(
                f"the certified gains of rule(s) {bad.tolist()} have no finite, non-negative "
                f"certificate margin (got {self._margin[bad].tolist()}); the designer "
                f"{type(self.designer).__name__} must report Design.margin")
        return {"n": self._n, "m": self._m, "K": self._K[:rows].copy(),
                "u0": self._u0[:rows].copy(), "revision": self._rev[:rows].copy(),
                "margin": self._margin[:rows].copy(), "input_bound": self._bound[:rows].copy()}

    def load_state(self, state: Any) -> None:
        """Restore :meth:`state_dict` into this controller (which has designed nothing),
        checked: finite gains and offsets, revisions >= -1, and for every rule with gains a
        finite, non-negative margin. On a problem the controller is unchanged."""
        r = StateReader(state, "controller gains")
        if np.any(self._rev >= 0):
            raise StateError("PDCController.load_state needs a controller without gains")
        n, m = r.int("n"), r.int("m")
        revision = r.array("revision", (None,), "i", low=-1)
        rows = revision.shape[0]
        if rows and (n < 1 or m < 1):
            raise r.fail("n", f"and m must be >= 1 for a controller with gains, got {n}, {m}")
        K, u0 = r.array("K", (rows, m, n)), r.array("u0", (rows, m))
        margin = r.array("margin", (rows,), finite=False)
        bound = r.array("input_bound", (rows,), "b")
        has = revision >= 0
        bad = np.flatnonzero(has & ~(np.isfinite(margin) & (margin >= 0.0)))
        if bad.size:
            raise r.fail("margin", f"must be finite and >= 0 for every rule with gains; rule(s) "
                         f"{bad.tolist()} have {margin[bad].tolist()}")
        r.finish()
        self._allocate(n, m, rows)
        self._K[:], self._u0[:], self._rev[:] = K, u0, revision
        self._margin[:], self._bound[:] = margin, bound
