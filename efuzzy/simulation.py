"""``efuzzy.simulate``: one call runs the evolving closed loop and measures it (section 4.3)."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from threadpoolctl import threadpool_limits

from . import metrics as M
from ._validation import as_vector, check_int
from .errors import DivergenceError, ValidationError
from .history import History, history_target
from .loop import ClosedLoop, check_window
from .online import OnlineController
from .plant import check_plant
from .plants.adapters import as_plant

__all__ = ["simulate", "prepare_simulation", "Simulation", "SimulationResult"]


@dataclass
class SimulationResult:
    """Outcome of :func:`simulate`.

    Attributes
    ----------
    trajectory : one row per step ``k`` with the columns every loop records
        (:mod:`efuzzy.history`): states ``x1..xn``, inputs ``u1..um`` and their linear
        parts ``u_lin1..``, ``rules``, ``active``, ``design`` (``off``, ``skipped`` or the
        controller's step status), ``design_message`` (why a design failed), ``margin``,
        ``solve_time``, ``input_bound``, ``skipped``, one-step estimates ``xhat1..`` of
        ``x(k+1)``, ``r1..`` (with a reference), ``saturated``, ``deadline_missed`` and the
        learner's change detections ``detections``, ``detection_rules``,
        ``detection_statistic`` (:mod:`efuzzy.change`).
    metrics : ``rules``, ``rmse``, ``settling_steps``, ``energy``, ``max_abs_u``,
        ``max_abs_u_linear``, ``certified_fraction``, design counters, ``saturated_steps``,
        ``deadline_misses``, ``detections`` (every change detection of the run) and
        ``first_detection`` (the step of the first; None without one); with ``change_at``
        also ``recovery_steps``, ``detection_delay`` and ``detections_before_change``
        (:func:`simulate`).
    loop : the :class:`~efuzzy.loop.ClosedLoop` at the end of the run (``loop.online`` is
        its :class:`~efuzzy.online.OnlineController`).
    history_path : the file the trajectory was streamed to (``history=PATH``), or None.
    """

    trajectory: pd.DataFrame
    metrics: dict[str, Any]
    loop: ClosedLoop = field(repr=False)
    history_path: os.PathLike | None = None


def _columns(traj: pd.DataFrame, prefix: str, count: int) -> np.ndarray:
    """(steps, count) array of the columns ``prefix1..``, column-major like
    ``DataFrame.to_numpy()`` of a float block (so sums over it add in the same order), without
    the cost of selecting a sub-frame."""
    return np.array([traj[f"{prefix}{j + 1}"].to_numpy() for j in range(count)]).T


def _metrics(
    traj: pd.DataFrame, n: int, m: int, k_on: int, k_off: int, target: np.ndarray,
    bands: Any, rules: int,
) -> dict[str, Any]:
    """The run's metrics; ``rules`` is the learner's final count (for an empty run)."""
    X = _columns(traj, "x", n) - target
    xhat = _columns(traj, "xhat", n)[:-1] - target[1:]
    ok = np.all(np.isfinite(xhat), axis=1)
    out: dict[str, Any] = {
        "rules": int(traj["rules"].iloc[-1]) if len(traj) else rules,
        "rmse": M.rmse(X[1:][ok], xhat[ok]) if ok.any() else float("nan"),
        "skipped": int(traj["skipped"].sum()),
    }
    hits = traj["detections"].to_numpy()
    first = np.flatnonzero(hits)
    out["detections"] = int(hits.sum())
    out["first_detection"] = int(traj["k"].iloc[first[0]]) if first.size else None
    window = slice(k_on, k_off)
    status = traj["design"].iloc[window]
    attempted = status.isin(["certified", "relaxed", "failed"])
    # a clipped input is not the certified law's: such a step never counts as certified
    certified = status.isin(["certified", "relaxed"]) & ~traj["saturated"].iloc[window]
    if k_off > k_on and len(X) <= k_on:  # diverged before the controller came on
        nan = float("nan")
        out.update(settling_steps=None, energy=float("inf"), max_abs_u=nan,
                   max_abs_u_linear=nan, certified_fraction=nan, designs=0, design_failures=0,
                   relaxed_designs=0, final_error=float("inf"), saturated_steps=0,
                   deadline_misses=0)
    elif k_off > k_on:
        if bands is None:
            reach = np.max(np.abs(X[:k_on]), axis=0) if k_on > 0 else np.ones(n)
            bands = 0.02 * reach
        Xw = X[window]
        U = _columns(traj, "u", m)[window]
        UL = _columns(traj, "u_lin", m)[window]
        peak, peak_lin = M.input_peaks(U, UL)
        out.update(
            settling_steps=M.settling_steps(Xw, bands),
            energy=M.energy(Xw),
            max_abs_u=peak,
            max_abs_u_linear=peak_lin,
            certified_fraction=float(certified.sum() / attempted.sum())
            if attempted.any() else float("nan"),
            designs=int(attempted.sum()),
            design_failures=int((status == "failed").sum()),
            relaxed_designs=int((status == "relaxed").sum()),
            final_error=float(np.linalg.norm(Xw[-1])),
            saturated_steps=int(traj["saturated"].iloc[window].sum()),
            deadline_misses=int(traj["deadline_missed"].iloc[window].sum()),
        )
        if "r1" in traj:
            settled = out["settling_steps"]
            err = np.linalg.norm(Xw[settled:], axis=1) if settled is not None else None
            out.update(
                tracking_error=float(err.mean()) if err is not None else float("nan"),
                tracking_error_max=float(err.max()) if err is not None else float("nan"),
            )
    return out


def _change_metrics(traj: pd.DataFrame, settled: int | None, window: tuple[int, int],
                    change_at: int) -> dict[str, Any]:
    """``recovery_steps``, ``detection_delay`` and ``detections_before_change`` of a run whose
    plant changes at ``change_at`` (see :func:`simulate`); a change at or after ``k_off``
    has no recovery under control (None)."""
    k = traj["k"].to_numpy()
    hits = traj["detections"].to_numpy()
    after = k[(hits > 0) & (k >= change_at)]
    k_on, k_off = window
    recovered = settled is not None and change_at < k_off
    return {
        "recovery_steps": max(0, k_on + settled - change_at) if recovered else None,
        "detection_delay": int(after[0] - change_at) if after.size else None,
        "detections_before_change": int(hits[k < change_at].sum()),
    }


@dataclass
class Simulation:
    """A checked, built closed loop that :meth:`run` steps and measures
    (from :func:`prepare_simulation`)."""

    loop: ClosedLoop
    record: History = field(repr=False)
    steps: int
    bands: np.ndarray | None
    change_at: int | None
    history_path: os.PathLike | None

    def run(self) -> SimulationResult:
        """Step the loop ``steps`` times (or until the plant diverges) and measure the run;
        see :func:`simulate`. A Simulation runs once."""
        loop, online, record = self.loop, self.loop.online, self.record
        if loop.k:
            raise ValidationError(
                f"this Simulation has already run ({loop.k} steps): a Simulation runs once; "
                "call prepare_simulation again for another run")
        window = (loop.k_on, loop.k_off)
        n, m = loop.plant.n_states, loop.plant.n_inputs
        diverged_at = None
        try:
            with threadpool_limits(1):
                for _ in range(self.steps):
                    try:
                        loop.step()
                    except DivergenceError:
                        diverged_at = loop.k
                        break
        finally:
            online.close()
        traj = record.frame()
        target = (np.broadcast_to(loop.setpoint, (len(traj), n))
                  if loop.reference is None else loop.reference.samples(len(traj)))
        metrics = _metrics(traj, n, m, window[0], window[1], target, self.bands,
                           online.learner.n_rules)
        metrics["diverged_at"] = diverged_at
        if diverged_at is not None and diverged_at < window[1]:
            metrics.update(settling_steps=None, energy=float("inf"), final_error=float("inf"))
            if loop.reference is not None:
                metrics.update(tracking_error=float("nan"), tracking_error_max=float("nan"))
        if self.change_at is not None:
            metrics.update(_change_metrics(traj, metrics.get("settling_steps"), window,
                                           self.change_at))
        return SimulationResult(traj, metrics, loop, self.history_path)


def prepare_simulation(
    plant: Any,
    learner: Any,
    designer: Any = None,
    solver: Any = None,
    steps: int = 600,
    control: tuple[int, int] | None = (500, 600),
    x0: Any = None,
    *,
    fallback: str = "relax",
    unexplored: str = "nearest",
    setpoint: Any = None,
    bands: Any = None,
    measurement_noise: float = 0.0,
    process_noise: float = 0.0,
    seed: int = 0,
    on_invalid: str = "raise",
    reference: Any = None,
    tracking: str = "feedforward",
    input_limits: Any = None,
    deadline: float | None = None,
    history: bool | str | os.PathLike = True,
    chunk_rows: int = 65_536,
    change_at: int | None = None,
) -> Simulation:
    """Check every argument of :func:`simulate` and build its loop, without stepping it.

    Takes the parameters of :func:`simulate`; :meth:`Simulation.run` runs it. A study
    checks its configurations with this before any run starts. Raises
    :class:`~efuzzy.errors.ValidationError` for the first bad argument.
    """
    steps = check_int("steps", steps, 1)
    window = check_window(control, steps)
    if change_at is not None:
        change_at = check_int("change_at", change_at, 0, steps - 1)
    path = history_target(history)
    if path is False:
        raise ValidationError("history=False: simulate measures the run from its trajectory; "
                              "give True (in memory) or a file path")
    plant = as_plant(plant)
    check_plant(plant)
    n, m = plant.n_states, plant.n_inputs
    if bands is not None:
        bands = as_vector("bands", bands, n)
        if np.any(bands < 0):
            raise ValidationError(f"bands must be non-negative, got {bands.tolist()}")
    record = History(n, m, reference=reference is not None, target=path, keep=True,
                     chunk_rows=chunk_rows)
    online = OnlineController(
        learner, designer, solver, setpoint=setpoint,
        input_limits=plant.input_limits if input_limits is None else input_limits,
        deadline=deadline, fallback=fallback, on_invalid=on_invalid, unexplored=unexplored,
        reference=reference, tracking=tracking, n_states=n, n_inputs=m, history=record)
    loop = ClosedLoop(plant, online, control=window, x0=x0,
                      measurement_noise=measurement_noise, process_noise=process_noise,
                      seed=seed)
    return Simulation(loop, record, steps, bands, change_at, path or None)


def simulate(
    plant: Any,
    learner: Any,
    designer: Any = None,
    solver: Any = None,
    steps: int = 600,
    control: tuple[int, int] | None = (500, 600),
    x0: Any = None,
    *,
    fallback: str = "relax",
    unexplored: str = "nearest",
    setpoint: Any = None,
    bands: Any = None,
    measurement_noise: float = 0.0,
    process_noise: float = 0.0,
    seed: int = 0,
    on_invalid: str = "raise",
    reference: Any = None,
    tracking: str = "feedforward",
    input_limits: Any = None,
    deadline: float | None = None,
    history: bool | str | os.PathLike = True,
    chunk_rows: int = 65_536,
    change_at: int | None = None,
) -> SimulationResult:
    """Run the evolving closed loop of Fig. 1 and measure it.

    Parameters
    ----------
    plant : Plant instance, registry name, class, or a discrete-time python-control system
        (``control.NonlinearIOSystem`` with ``dt=True``, or a discrete ``StateSpace``).
    learner, designer, solver : instance, registry name or class (``designer=None``: open
        loop; ``solver=None``: the designer's default).
    steps : number of steps ``k = 0 .. steps-1``.
    control : ``(k_on, k_off)`` window of the controller, inside ``[0, steps]``.
    x0 : initial state (default: the plant's).
    fallback, unexplored : what a failed design, and a state no rule covers, do; see
        :mod:`efuzzy.controller` (checked also for an open loop).
    setpoint : equilibrium to regulate to (default: origin).
    bands : settling bands per state (default: 2 % of the largest ``|x_j - x*_j|`` before
        ``k_on``, the paper's rule; for the Henon map the paper quotes 0.0256 and 0.0077).
    measurement_noise, process_noise, seed : Gaussian noise, see :class:`ClosedLoop`.
    on_invalid : ``"raise"`` or ``"skip"`` non-finite measurements, see :class:`ClosedLoop`.
    reference : a trajectory ``r(k)`` to follow instead of a setpoint (a
        :class:`~efuzzy.reference.Reference`, a callable ``k -> r(k)``, an array; see
        :mod:`efuzzy.reference`). Settling, energy and bands are then taken on the tracking
        error ``x(k) - r(k)``, the trajectory gains columns ``r1..rn`` and the metrics
        ``tracking_error`` (mean ``||x(k) - r(k)||`` over the settled part of the window,
        ``k_on + settling_steps <= k < k_off``; NaN if it never settles) and
        ``tracking_error_max``.
    tracking : ``"feedforward"`` (learn in absolute coordinates, per-rule feedforward) or
        ``"shift"`` (learner coordinates centred on ``r(k)``), see :class:`ClosedLoop`.
    input_limits : per-input ``(low, high)`` actuator limits (default: the plant's
        ``input_limits``; given ones must lie inside the plant's): the commanded input never
        leaves them, the design bounds the total local input to them, saturated steps are
        counted (``saturated_steps``) and never count as certified (:mod:`efuzzy.online`).
    deadline : seconds allowed for one step's design (:class:`~efuzzy.controller.PDCController`);
        misses are counted in ``deadline_misses``.
    history : True keeps the trajectory in memory; a ``.parquet`` or ``.csv`` path also
        streams it there as the run goes, in chunks of ``chunk_rows`` rows
        (``history_path``).
    change_at : the step ``0 <= change_at < steps`` at which the plant changes (a fault
        scenario; None: it does not). It adds three metrics counted from that step:
        ``recovery_steps`` (steps from ``change_at`` until the state re-enters and holds the
        band to ``k_off``, i.e. ``k_on + settling_steps - change_at``, 0 if it never left
        it; None if it does not hold it at ``k_off - 1`` or the change comes at or after
        ``k_off``), ``detection_delay`` (the first
        change detection at or after ``change_at``, minus ``change_at``; None without one)
        and ``detections_before_change`` (detections before the change: false alarms).

    Returns
    -------
    SimulationResult
        ``trajectory`` (pandas, one row per step) and ``metrics``. A run whose plant state
        diverges (non-finite or beyond :data:`efuzzy.loop.DIVERGENCE_BOUND`) stops there:
        ``metrics["diverged_at"]`` is the step whose update diverged, whose row is not in the
        trajectory (None when the run completes; 0, with an empty trajectory, when the very
        first update diverges), and a divergence inside the window counts as never settling,
        with
        infinite energy; settling steps, energy and
        input peaks are taken over the steps ``k_on <= k < k_off`` at which the controller acts
        (``settling_steps`` is None when the state is outside the band at ``k_off - 1``).
    """
    return prepare_simulation(
        plant, learner, designer, solver, steps, control, x0, fallback=fallback,
        unexplored=unexplored, setpoint=setpoint, bands=bands,
        measurement_noise=measurement_noise, process_noise=process_noise, seed=seed,
        on_invalid=on_invalid, reference=reference, tracking=tracking,
        input_limits=input_limits, deadline=deadline, history=history, chunk_rows=chunk_rows,
        change_at=change_at).run()
