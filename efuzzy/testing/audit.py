"""An independent audit of closed-loop runs: no uncertified gain is ever applied.

:class:`AuditingDesigner` records every :class:`~efuzzy.types.Design` a designer returns
during a run (:class:`DesignRecord`); :func:`audit` then re-verifies every certified one from
scratch -- the LMI certificate on the re-formulated problem (for an
:class:`~efuzzy.designers.LMIDesigner`), Schur stability of ``A^i + B^i K^i`` on the
snapshot's models, the input bound at the design state -- and recomputes every applied input
``u(k) = sum_i mu^ir(x(k)) (K^i x(k) + u0^i)``, eq. (controlest), from re-verified gains only.
:func:`audited_simulate` does both around one :func:`efuzzy.simulate` call.

>>> from efuzzy.testing.audit import audited_simulate
>>> result, report = audited_simulate("henon", "ss-fbem", "fuzzy-lyapunov")  # doctest: +SKIP
>>> report.ok  # doctest: +SKIP
True
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import registry
from ..designer import Designer
from ..designers.lmi_designer import LMIDesigner
from ..lmi.certificate import check
from ..simulation import SimulationResult, simulate
from ..solver import Solver
from ..types import Design, RuleBase

__all__ = ["DesignRecord", "AuditingDesigner", "Audit", "audit", "audited_simulate"]


@dataclass(frozen=True)
class DesignRecord:
    """One call of a designer: its inputs and the :class:`Design` it returned."""

    designer: Designer
    rule_base: RuleBase
    x: np.ndarray
    rules: tuple[int, ...]
    design: Design


class AuditingDesigner(Designer):
    """Delegates to ``designer`` and appends a :class:`DesignRecord` of every call to ``log``.

    The variants a controller asks for (:meth:`relaxed`, :meth:`with_input_limits`) are
    wrapped too and share the log, so the log holds every design the controller could have
    stored.

    Parameters
    ----------
    designer : Designer, class or registry name
        The designer audited.
    log : list of DesignRecord, optional
        The list records are appended to (default: a new one).
    """

    def __init__(self, designer: Any, log: list[DesignRecord] | None = None) -> None:
        self.designer = registry.make("designer", designer)
        self.log = [] if log is None else log

    def relaxed(self) -> AuditingDesigner | None:
        """The wrapped designer's relaxed variant, audited into the same log (None when the
        wrapped designer has none)."""
        inner = self.designer.relaxed()
        return None if inner is None else AuditingDesigner(inner, self.log)

    def with_input_limits(self, limits: Any) -> AuditingDesigner | None:
        """The wrapped designer's variant for actuator ``limits``, audited into the same log
        (None when the wrapped designer has none)."""
        inner = self.designer.with_input_limits(limits)
        return None if inner is None else AuditingDesigner(inner, self.log)

    def design(self, rule_base: RuleBase, x: np.ndarray, rules: np.ndarray,
               solver: Solver | None = None) -> Design:
        """The wrapped designer's design, recorded in :attr:`log`."""
        out = self.designer.design(rule_base, x, rules, solver)
        self.log.append(DesignRecord(
            self.designer, rule_base, np.array(x, dtype=float), tuple(int(r) for r in rules),
            out))
        return out


@dataclass
class Audit:
    """Outcome of :func:`audit`.

    ``uncertified_applied`` counts control steps whose applied input is not the PDC input of
    re-verified gains -- zero for a sound controller. ``rejected`` lists the designs that
    claimed a certificate the audit could not reproduce.
    """

    designs: int = 0
    certified: int = 0
    verified: int = 0
    rejected: list[tuple[int, str]] = field(default_factory=list)
    control_steps: int = 0
    uncertified_applied: int = 0
    mismatches: list[tuple[int, float]] = field(default_factory=list)
    worst_margin: float = float("inf")

    @property
    def ok(self) -> bool:
        return self.uncertified_applied == 0 and not self.rejected


def _verify(record: DesignRecord, tol: float) -> str:
    """Why a certified design fails re-verification ("" when it passes)."""
    d, rb, idx = record.design, record.rule_base, np.asarray(record.rules, dtype=np.intp)
    if d.K is None or d.u0 is None:
        return "certified without gains"
    c, m, n = len(idx), rb.n_inputs, rb.n_states
    if d.K.shape != (c, m, n) or d.u0.shape != (c, m):
        return f"gain shapes {d.K.shape}, {d.u0.shape} do not fit {c} rules"
    if not (np.isfinite(d.K).all() and np.isfinite(d.u0).all()):
        return "non-finite gains"
    radius = np.max(np.abs(np.linalg.eigvals(rb.A[idx] + rb.B[idx] @ d.K)), axis=-1)
    if not np.all(radius < 1.0):
        return f"A + B K not Schur: spectral radius {radius.max():.6g}"
    if not isinstance(record.designer, LMIDesigner):
        return ""
    y = d.extras.get("y")
    if y is not None:
        cert = check(record.designer.formulate(rb, record.x, idx), y)
        if not cert.ok:
            return f"certificate not reproduced: {cert.message}"
    zeta = record.designer.zeta
    if d.input_bound and zeta is not None:
        peak = float(np.linalg.norm(d.K @ record.x, axis=-1).max())
        if peak > zeta * (1.0 + tol):
            return f"||K x|| = {peak:.6g} > zeta = {zeta}"
    return ""


def _replay(learner: Any, e: np.ndarray, u: np.ndarray, valid: np.ndarray) -> Iterator[RuleBase]:
    """The rule base the loop saw at each step, rebuilt by a fresh learner (eq. order of
    :class:`~efuzzy.loop.ClosedLoop`: learn the previous transition, then snapshot)."""
    prev = None
    for k in range(e.shape[0]):
        if valid[k] and prev is not None:
            learner.learn_one(e[prev], u[prev], e[k])
        yield learner.rule_base()
        prev = k if valid[k] else None


def audit(
    trajectory: Any,
    log: Sequence[DesignRecord],
    learner: Any,
    *,
    fallback: str = "relax",
    unexplored: str = "nearest",
    setpoint: Any = None,
    window: tuple[int, int] | None = None,
    tol: float = 1e-9,
) -> Audit:
    """Re-verify a closed-loop run from its trajectory and its designer's log alone.

    Parameters
    ----------
    trajectory : the run's :attr:`~efuzzy.simulation.SimulationResult.trajectory`.
    log : the :class:`DesignRecord` s of an :class:`AuditingDesigner` used for the run.
    learner : a fresh learner configured like the run's (``learner.clone()`` before the run);
        it replays the stream to rebuild the rule base of every step.
    fallback, unexplored : the controller's policies (:mod:`efuzzy.controller`).
    setpoint : the run's setpoint (default origin).
    window : the run's control window ``(k_on, k_off)``; default: the steps whose design
        status is not ``"off"`` (which leaves out skipped samples inside the window).
    tol : relative tolerance of the input comparison and of the input bound.

    Notes
    -----
    Needs a noise-free run (the learner's inputs are rebuilt from the states). The expected
    input of a control step uses only gains of certified designs that pass re-verification,
    stored as :class:`~efuzzy.controller.PDCController` stores them; a step whose measurement
    was skipped must hold the previous input.
    """
    n = int(sum(c.startswith("x") and c[1:].isdigit() for c in trajectory.columns))
    m = int(sum(c.startswith("u") and c[1:].isdigit() for c in trajectory.columns))
    X = trajectory[[f"x{j + 1}" for j in range(n)]].to_numpy()
    U = trajectory[[f"u{j + 1}" for j in range(m)]].to_numpy()
    valid = ~trajectory["skipped"].to_numpy(dtype=bool)
    e = X - (np.zeros(n) if setpoint is None else np.asarray(setpoint, dtype=float))
    status = trajectory["design"].to_numpy()
    out = Audit(designs=len(log))
    K: dict[int, np.ndarray] = {}
    u0: dict[int, np.ndarray] = {}
    queue = list(log)
    expected = np.zeros(m)
    inside = status != "off"
    if window is not None:
        inside = (np.arange(len(status)) >= window[0]) & (np.arange(len(status)) < window[1])
    for k, rb in enumerate(_replay(learner, e, U, valid)):
        if not inside[k]:
            continue
        if valid[k]:
            while (status[k] in ("certified", "relaxed", "failed") and queue
                   and np.array_equal(queue[0].x, e[k])):
                rec = queue.pop(0)
                if not rec.design.certified:
                    continue
                out.certified += 1
                why = "" if _same(rec.rule_base, rb) else "designed on another rule base"
                why = why or _verify(rec, tol)
                if why:
                    out.rejected.append((k, why))
                    continue
                out.verified += 1
                out.worst_margin = min(out.worst_margin, float(rec.design.margin))
                for j, i in enumerate(rec.design.rules):
                    K[i], u0[i] = rec.design.K[j], rec.design.u0[j]
            expected = _pdc(rb, e[k], K, u0, fallback, unexplored, m)
        out.control_steps += 1
        gap = float(np.max(np.abs(U[k] - expected)))
        if gap > tol * (1.0 + float(np.max(np.abs(expected)))):
            out.uncertified_applied += 1
            out.mismatches.append((k, gap))
    out.rejected += [(-1, "design never matched to a control step")] * sum(
        r.design.certified for r in queue)
    return out


def _pdc(rb: RuleBase, x: np.ndarray, K: dict, u0: dict, fallback: str, unexplored: str,
         m: int) -> np.ndarray:
    """Eq. (controlest) from the audited gains, written out rule by rule."""
    mu = rb.activations(x) if rb.n_rules else np.zeros(0)
    acting = {int(i): float(mu[i]) for i in np.flatnonzero(mu)}
    if not acting and rb.n_rules and unexplored == "nearest":
        acting = {rb.nearest(x): 1.0}
    if fallback != "keep":
        acting = {i: w for i, w in acting.items() if i in K}
        total = sum(acting.values())
        acting = {i: w / total for i, w in acting.items()}
    u = np.zeros(m)
    for i, w in acting.items():
        if i in K:
            u += w * (K[i] @ x + u0[i])
    return u


def _same(a: RuleBase, b: RuleBase) -> bool:
    return a.equals(b)


def audited_simulate(
    plant: Any, learner: Any, designer: Any, solver: Any = None, **simulate_params: Any
) -> tuple[SimulationResult, Audit]:
    """:func:`efuzzy.simulate` with ``designer`` audited, and the :func:`audit` of the run.

    Parameters
    ----------
    plant, learner, designer, solver
        As for :func:`efuzzy.simulate`; the learner must be fresh (it is cloned before the
        run to replay the stream).
    **simulate_params
        The other arguments of :func:`efuzzy.simulate` (``steps``, ``control``,
        ``fallback``, ...). ``fallback``, ``unexplored``, ``setpoint`` and ``control`` are
        passed to :func:`audit` too. The run must be noise-free (see :func:`audit`).

    Returns
    -------
    tuple
        The :class:`~efuzzy.simulation.SimulationResult` and the :class:`Audit`.
    """
    learner = registry.make("learner", learner)
    replay = learner.clone()
    audited = AuditingDesigner(designer)
    result = simulate(plant, learner, audited, solver, **simulate_params)
    policies = {k: simulate_params[k] for k in ("fallback", "unexplored", "setpoint")
                if k in simulate_params}
    control = simulate_params.get("control")
    report = audit(result.trajectory, audited.log, replay, window=control, **policies)
    return result, report
