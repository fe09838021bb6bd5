"""The evolving controller driven one sample at a time by whoever owns the loop.

:class:`OnlineController` is the controller half of Fig. 1: the learner, the designer, the
solver and the PDC law. One call of :meth:`OnlineController.step` at step ``k``::

    y(k)                                       the caller's measurement (checked)
    e(k) = y(k) - x*                           learner coordinates (setpoint x*, or r(k))
    learner.learn_one(e(k-1), u(k-1), e(k))    the last transition (and its detected
                                               changes, ``learner.changes``)
    if control:
        rb = learner.rule_base()               the only thing the designer sees
        controller.update(rb, e(k))            redesign active rules whose models changed
        u(k) = controller.control(rb, e(k))    PDC, eq. (controlest)
    otherwise u(k) = 0
    u(k) = clip(u(k), input_limits)            the commanded input never leaves the limits
    x~(k+1) = learner.predict_one(e(k), u(k))  a-priori estimate, eq. (outest)
    return u(k)

and one row of the log (:mod:`efuzzy.history`). The simulated loop
(:class:`efuzzy.loop.ClosedLoop`, :func:`efuzzy.simulate`) is this object plus a plant and
noise: the simulated and the real loop run one code path.

With a reference ``r(k)`` (:mod:`efuzzy.reference`) the controller follows it instead of a
fixed ``x*``: ``tracking="shift"`` puts the origin of the learner's coordinates at ``r(k)``
(``e = y - r(k)``, a setpoint that moves); ``tracking="feedforward"`` keeps the learner in
absolute coordinates and hands the PDC law ``(r(k), r(k+1))`` (per-rule feedforward, see
:mod:`efuzzy.controller`).

Actuator limits (``input_limits``): the design bounds each rule's total local input to the
box (:meth:`efuzzy.designer.Designer.with_input_limits`, where the designer can), and the
blended input is clipped to it in any case; a clipped step is marked ``saturated`` in the
log and is never counted as certified (:func:`efuzzy.simulate`'s metrics). Deadlines: see
:class:`efuzzy.controller.PDCController`; a miss is marked ``deadline_missed``.
:attr:`OnlineController.step_time` is the wall time of the last step (learn, design,
control, predict): the latency of the online step. It is kept out of the log, which stays
the same, bit for bit, for the same inputs.

Saving (:meth:`OnlineController.save`, :meth:`OnlineController.load`, :mod:`efuzzy.persist`):
the learner's state, the certified gains and the law's settings, as versioned JSON plus an
``.npz``; the loaded controller's next step is the uninterrupted one's, bit for bit.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ._validation import _short, all_finite, as_vector, check_choice, check_int
from .controller import FALLBACKS, UNEXPLORED, PDCController
from .designer import Designer
from .errors import EfuzzyError, ValidationError
from .history import History, history_target
from .law import TRACKING
from .learner import Learner
from .plant import check_input_limits
from .reference import Reference, as_reference
from .registry import make
from .solver import Solver

__all__ = ["OnlineController", "ON_INVALID", "TRACKING"]

ON_INVALID = ("raise", "skip")


class OnlineController:
    """Learner, designer, solver and PDC law, driven one sample at a time by the caller.

    >>> import efuzzy
    >>> ctl = efuzzy.OnlineController(efuzzy.make("learner", "ss-fbem"), "fuzzy-lyapunov")
    >>> u = ctl.step([1.0, 0.0], control=False)   # learn only: u = 0

    Parameters
    ----------
    learner : a :class:`~efuzzy.learner.Learner` instance, class or registry name (it
        learns in place).
    designer : a :class:`~efuzzy.designer.Designer` instance, class or registry name, or
        None (learn and predict only: every step returns zeros).
    solver : instance, class or registry name of the SDP solver handed to the designer
        (None: the designer's default).
    setpoint : equilibrium ``x*`` to regulate to; learner and controller work in the shifted
        coordinates ``e = y - x*`` (default: the origin). Exclusive with ``reference``.
    input_limits : one ``(low, high)`` pair per input (finite, ``low < high``, 0 inside):
        the actuator's limits (module docstring), or None.
    deadline : float > 0 or None
        Seconds allowed for one step's design (:class:`~efuzzy.controller.PDCController`).
    fallback : {"keep", "withhold", "relax"}
        What a failed design does (:mod:`efuzzy.controller`).
    on_invalid : {"raise", "skip"}
        A non-finite measurement raises :class:`~efuzzy.errors.ValidationError` and changes
        nothing (default), or is skipped and counted in :attr:`skipped`: the learner learns
        from no transition that touches it, the controller holds the previous input and does
        not redesign. A measurement of the wrong shape or type always raises.
    unexplored : {"nearest", "zero"}
        What a state that no rule covers gets (:mod:`efuzzy.controller`).
    reference : a trajectory ``r(k)`` to follow (anything
        :func:`efuzzy.reference.as_reference` accepts), or None.
    tracking : {"feedforward", "shift"}
        How ``reference`` is followed (module docstring).
    n_states, n_inputs : dimensions; by default ``n_states`` comes from ``setpoint``,
        ``reference`` or the first measurement, ``n_inputs`` from ``input_limits``, else 1
        (the paper's single input).
    history : True keeps the log in memory (:attr:`log`); False keeps none; a ``.parquet``
        or ``.csv`` path streams it there (:meth:`close` finishes the file); or a
        :class:`~efuzzy.history.History` to write to.

    Attributes
    ----------
    k : the index of the next step. skipped, saturated_steps, deadline_misses : counters.
    step_time : wall seconds of the last :meth:`step` (NaN before the first).
    controller : the :class:`~efuzzy.controller.PDCController` (None without a designer).
    """

    def __init__(
        self,
        learner: Any,
        designer: Any,
        solver: Any = None,
        *,
        setpoint: Any = None,
        input_limits: Any = None,
        deadline: float | None = None,
        fallback: str = "relax",
        on_invalid: str = "raise",
        unexplored: str = "nearest",
        reference: Any = None,
        tracking: str = "feedforward",
        n_states: int | None = None,
        n_inputs: int | None = None,
        history: bool | str | Any = True,
    ) -> None:
        self.learner = make("learner", learner)
        designer = None if designer is None else make("designer", designer)
        solver = None if solver is None else make("solver", solver)
        for arg, value, kind in (("learner", self.learner, Learner),
                                 ("designer", designer, Designer), ("solver", solver, Solver)):
            if value is not None and not isinstance(value, kind):
                raise ValidationError(f"{arg} must be an efuzzy {kind.__name__} (instance, "
                                      f"class or registry name), got {type(value).__name__}")
        fallback = check_choice("fallback", fallback, FALLBACKS)
        unexplored = check_choice("unexplored", unexplored, UNEXPLORED)
        self.on_invalid = check_choice("on_invalid", on_invalid, ON_INVALID)
        self.tracking = check_choice("tracking", tracking, TRACKING)
        if reference is not None and setpoint is not None:
            raise ValidationError(
                "give either setpoint (a fixed x*) or reference (a trajectory r(k)), not both; "
                "a constant reference is a setpoint"
            )
        self.n_inputs = None if n_inputs is None else check_int("n_inputs", n_inputs, 1)
        limits = None if input_limits is None else check_input_limits(
            "input_limits", input_limits, self.n_inputs)
        if self.n_inputs is None:
            self.n_inputs = 1 if limits is None else limits.shape[0]
        self.input_limits = limits
        self.n_states = None if n_states is None else check_int("n_states", n_states, 1)
        if self.n_states is None and setpoint is not None:
            self.n_states = as_vector("setpoint", setpoint).shape[0]
        if self.n_states is None and reference is not None:
            if isinstance(reference, Reference):
                self.n_states = reference.n_states
            elif callable(reference) or isinstance(reference, Mapping):
                raise ValidationError(
                    "n_states must be given with a reference callable or table (its length "
                    "is not known before the first step)")
            else:
                self.n_states = int(np.shape(reference)[-1]) if np.ndim(reference) else 1
        self.reference = None if reference is None else as_reference(reference, self.n_states)
        self._setpoint_arg = setpoint
        self.controller = None if designer is None else PDCController(
            designer, solver, fallback, unexplored, input_limits=limits, deadline=deadline)
        self.fallback, self.unexplored = fallback, unexplored
        self.solver = solver
        self._history_arg = history if isinstance(history, History) else history_target(history)
        self.history: History | None = None
        self.k = 0
        self.skipped = self.saturated_steps = self.deadline_misses = 0
        self.step_time = float("nan")
        self.last: dict[str, Any] | None = None
        self._prev: tuple[np.ndarray, np.ndarray] | None = None
        self._zero_u = np.zeros(self.n_inputs)
        self._last = (self._zero_u, self._zero_u)
        self.setpoint: np.ndarray | None = None
        if self.n_states is not None:
            self._fix_states(self.n_states)

    # ------------------------------------------------------------------ set-up
    def _fix_states(self, n: int) -> None:
        """Fix the state dimension (at construction or from the first measurement)."""
        self.n_states = n
        sp = self._setpoint_arg
        self.setpoint = np.zeros(n) if sp is None else as_vector("setpoint", sp, n)
        target = self._history_arg
        if isinstance(target, History):
            if (target.n, target.m) != (n, self.n_inputs) or target.reference != (
                    self.reference is not None):
                raise ValidationError(
                    f"history has {target.n} states and {target.m} inputs"
                    f"{' with' if target.reference else ' without'} reference columns; this "
                    f"controller has {n} and {self.n_inputs}"
                    f"{' with' if self.reference is not None else ' without'}")
            self.history = target
        elif target is not False:
            self.history = History(n, self.n_inputs, reference=self.reference is not None,
                                   target=target, keep=target is None)

    def origin(self, k: int) -> np.ndarray:
        """Origin of the learner's coordinates at step ``k`` (``r(k)`` when shifting)."""
        if self.reference is not None and self.tracking == "shift":
            return self.reference(k)
        return self.setpoint

    def _target(self, k: int) -> tuple[np.ndarray, np.ndarray] | None:
        """``(r(k), r(k+1))`` for the feedforward law, else None."""
        if self.reference is None or self.tracking == "shift":
            return None
        return self.reference(k), self.reference(k + 1)

    def _measurement(self, y: Any) -> np.ndarray:
        """``y`` as a fresh float vector of ``n_states`` entries (non-finite entries pass)."""
        n = self.n_states
        if type(y) is np.ndarray and y.dtype == np.float64 and y.shape == (n,):
            return y.copy()
        arr = None if y is None else np.asarray(y)
        if arr is None or arr.dtype.kind not in "iuf":
            raise ValidationError(
                f"y (measurement at k={self.k}) must be a real vector, got {_short(y)}")
        if arr.ndim != 1 or (n is not None and arr.shape != (n,)):
            want = "a 1-D vector" if n is None else f"shape ({n},)"
            raise ValidationError(
                f"y (measurement at k={self.k}) must have {want}, got shape {arr.shape}")
        if n is None:
            if arr.shape[0] == 0:
                raise ValidationError(f"y (measurement at k={self.k}) is empty")
            self._fix_states(arr.shape[0])
        return np.array(arr, dtype=float)

    # -------------------------------------------------------------------- step
    def step(self, y: Any, control: bool = True, *, state: Any = None) -> np.ndarray:
        """One step: learn the transition into ``y``, design and control if asked.

        Parameters
        ----------
        y : the measurement ``y(k)`` (absolute coordinates), shape ``(n_states,)``.
        control : design and apply the PDC law (True), or only learn and return zeros.
        state : what the log records as ``x(k)`` (default ``y``; the simulated loop passes
            the plant's true state).

        Returns
        -------
        numpy.ndarray
            The commanded input ``u(k)``, shape ``(n_inputs,)``, inside ``input_limits``.

        Raises
        ------
        ValidationError
            ``y`` of the wrong shape or type, or not finite with ``on_invalid="raise"``, or
            ``control=True`` without a designer, or a log file already closed. Nothing is
            changed then.
        """
        t0 = time.perf_counter()
        if self.history is not None and self.history.closed:
            raise ValidationError(
                f"the log's file {self.history.target} is closed (close() was called): "
                "this controller cannot step on; load it from a saved state to go on")
        if control and self.controller is None:
            raise ValidationError(
                "control=True needs a designer: this OnlineController was built with "
                "designer=None (learn only); pass control=False")
        k, learner, controller = self.k, self.learner, self.controller
        y = self._measurement(y)
        e = y - self.origin(k)
        valid = all_finite(e)
        if not valid:
            if self.on_invalid == "raise":
                raise ValidationError(
                    f"measurement at k={k} is not finite: {y}; pass "
                    "on_invalid='skip' to skip missing samples"
                )
            self.skipped += 1
        changes = ()
        if valid and self._prev is not None:
            learner.learn_one(self._prev[0], self._prev[1], e)
            changes = learner.changes
        u = u_lin = self._zero_u
        design = None
        if control:
            if valid:  # the snapshot only where the controller acts: outside, it is unused
                rb = learner.rule_base()
                target = self._target(k)
                design = controller.update(rb, e, target)
                u, u_lin = controller.control(rb, e, target)
            else:
                u, u_lin = self._last
        saturated = False
        if self.input_limits is not None:
            clipped = np.clip(u, self.input_limits[:, 0], self.input_limits[:, 1])
            saturated = not np.array_equal(clipped, u)
            u = clipped
            self.saturated_steps += saturated
        if design is not None and design.deadline_missed:
            self.deadline_misses += 1
        row: dict[str, Any] = {"k": k, "x": y if state is None else state, "e": e,
                               "rules": learner.n_rules, "changes": changes}
        if self.reference is not None:
            row["r"] = self.reference(k)
        estimate = learner.predict_one(e, u) if valid else None
        if estimate is None and valid and learner.n_rules:
            raise EfuzzyError(
                f"learner {type(learner).__name__} gave no estimate at k={k} although it has "
                f"{learner.n_rules} rules (Learner.predict_one returns None only before any "
                "rule exists)")
        row.update(u=u, u_linear=u_lin, active=learner.n_active(e) if valid else 0,
                   design=design, estimate=estimate,
                   xhat=None if estimate is None else estimate + self.origin(k + 1),
                   skipped=not valid, saturated=saturated)
        self._prev = (e, u) if valid else None
        self._last = (u, u_lin)
        self.k = k + 1
        self.last = row
        if self.history is not None:
            self.history.add(row)
        self.step_time = time.perf_counter() - t0
        return u.copy()

    def learn(self, y: Any) -> None:
        """Learn the transition into ``y(k)`` and end the stream there.

        Nothing is designed, commanded, predicted or logged. No input follows ``y``, so a
        later :meth:`step` learns no transition out of it. For the last sample of a stream
        (e.g. before saving the learner).
        """
        k = self.k
        y = self._measurement(y)
        e = y - self.origin(k)
        if not all_finite(e):
            if self.on_invalid == "raise":
                raise ValidationError(
                    f"measurement at k={k} is not finite: {y}; pass "
                    "on_invalid='skip' to skip missing samples")
            self.skipped += 1
        elif self._prev is not None:
            self.learner.learn_one(self._prev[0], self._prev[1], e)
        self._prev = None
        self.k = k + 1

    # ------------------------------------------------------------------ saving
    def save(self, path: str | os.PathLike) -> Path:
        """Save this controller to the directory ``path`` (:mod:`efuzzy.persist`): the
        learner's state, the certified gains with their margins and revisions, the PDC
        law's settings and the configuration, as versioned JSON plus an ``.npz`` (no
        pickle), written atomically. :meth:`load` resumes from it; :func:`efuzzy.load_policy`
        applies the saved law alone.

        Raises
        ------
        StateError
            Something that cannot be saved (a learner without
            :meth:`~efuzzy.learner.Learner.state_dict`, a parameter that is not a number,
            string, array or plug-in, gains without a certificate margin). The
            previous state at ``path`` is kept then.
        """
        from .persist import save_controller

        return save_controller(self, path)

    @classmethod
    def load(
        cls, path: str | os.PathLike, *, learner: Any = None, designer: Any = None,
        solver: Any = None, deadline: float | bool | None = None, on_invalid: str | None = None,
        reference: Any = None, history: bool | str | Any = True,
    ) -> OnlineController:
        """The controller saved at ``path`` by :meth:`save`: its next :meth:`step` gives the
        input the uninterrupted controller would have given, bit for bit
        (:func:`efuzzy.persist.load_controller`, which documents the overrides).

        Raises
        ------
        StateError
            A missing, truncated, tampered or wrong-version state, naming the problem.
        """
        from .persist import load_controller

        return load_controller(path, learner=learner, designer=designer, solver=solver,
                               deadline=deadline, on_invalid=on_invalid, reference=reference,
                               history=history)

    # --------------------------------------------------------------------- log
    def retract(self) -> None:
        """Take the last step's row out of the log (the simulated loop does it for a step
        whose plant update diverged: that step is not part of the run)."""
        if self.history is not None:
            self.history.retract()

    @property
    def log(self) -> pd.DataFrame | None:
        """The log so far, one row per step (:mod:`efuzzy.history`); None when it is not
        kept in memory (``history=False`` or a file)."""
        if self.history is None or not self.history.keep:
            return None
        return self.history.frame()

    def close(self) -> None:
        """Finish the log's file (when streaming one; the controller cannot step after
        that). With an in-memory log it can go on stepping."""
        if self.history is not None:
            self.history.close()

    def __enter__(self) -> OnlineController:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
