"""The closed loop of Fig. 1, one time step at a time: a plant, noise and an online controller.

One step ``k`` of :class:`ClosedLoop`::

    y(k)  = plant.measure(k, x(k)) + v(k)      measurement (noise optional), checked
    u(k)  = controller.step(y(k), control=k_on <= k < k_off, state=x(k))
                                               learn, design, PDC, predict, log
                                               (:class:`~efuzzy.online.OnlineController`)
    x(k+1) = plant.step(k, x(k), u(k)) + w(k)  the real plant (eq. hen2), checked; process
                                               noise optional

The controller is the same object a user drives from their own loop: the simulated and the
real loop share one code path. The designer never receives the plant; the learner never
receives the designer.

What the plant returns is checked at this boundary (:func:`efuzzy.plant.plant_output`): a
float vector of ``n_states`` entries, else a :class:`~efuzzy.errors.ValidationError` naming
the plant. A next state with an entry of magnitude :data:`DIVERGENCE_BOUND` or more, or not
finite, raises :class:`~efuzzy.errors.DivergenceError` and takes the step's row back out of
the log (the step is not part of the run).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._validation import as_vector, check_int, check_range, largest_magnitude
from .controller import PDCController
from .errors import DivergenceError, ValidationError
from .learner import Learner
from .online import ON_INVALID, TRACKING, OnlineController
from .plant import Plant, check_plant, plant_output

__all__ = ["ClosedLoop", "ON_INVALID", "TRACKING", "DIVERGENCE_BOUND", "check_window"]

#: A plant state with an entry this large (or non-finite) ends the run as diverged, before
#: squares of it overflow in the learner's update.
DIVERGENCE_BOUND = 1e12


def check_window(control: Any, steps: int | None = None) -> tuple[int, int]:
    """The control window ``(k_on, k_off)`` with ``0 <= k_on <= k_off`` (``<= steps`` when
    given); None is "never" (``(steps, steps)``, or ``(-1, -1)`` without ``steps``)."""
    if control is None:
        return (steps, steps) if steps is not None else (-1, -1)
    bound = "" if steps is None else f" <= steps={steps}"
    if not (
        isinstance(control, (tuple, list)) and len(control) == 2
        and all(isinstance(k, (int, np.integer)) and not isinstance(k, bool) for k in control)
        and 0 <= control[0] <= control[1] and (steps is None or control[1] <= steps)
    ):
        raise ValidationError(
            f"control must be (k_on, k_off) with 0 <= k_on <= k_off{bound}, got {control!r}")
    return int(control[0]), int(control[1])


def _check_within(plant: Plant, limits: np.ndarray | None) -> None:
    """The loop's input limits must lie inside the plant's declared ones (if any): a wider
    box would let the actuator clip what the log records as applied."""
    if plant.input_limits is None:
        return
    box = np.asarray(plant.input_limits, dtype=float)
    if limits is None or (limits[:, 0] < box[:, 0]).any() or (limits[:, 1] > box[:, 1]).any():
        raise ValidationError(
            f"plant {type(plant).__name__} declares input_limits {box.tolist()}; the "
            f"controller's must lie inside them, got "
            f"{None if limits is None else limits.tolist()}")


class ClosedLoop:
    """Stateful closed loop: a plant, noise, and an :class:`~efuzzy.online.OnlineController`.

    Parameters
    ----------
    plant : a configured :class:`~efuzzy.plant.Plant`.
    learner : a configured :class:`~efuzzy.learner.Learner`, or a ready
        :class:`~efuzzy.online.OnlineController` (then ``controller``, ``setpoint``,
        ``on_invalid``, ``reference``, ``tracking``, ``input_limits`` and ``deadline`` are
        its own and must be left at their defaults here).
    controller : a :class:`~efuzzy.controller.PDCController` whose designer, solver,
        policies and deadline the loop's controller takes, or None for an open loop.
    control : ``(k_on, k_off)``: the controller acts for ``k_on <= k < k_off`` (None: never).
    x0 : initial state (default: the plant's).
    setpoint, on_invalid, reference, tracking : see
        :class:`~efuzzy.online.OnlineController`.
    measurement_noise, process_noise : standard deviations of Gaussian noise added to what the
        learner and controller see, and to the plant's next state.
    seed : seed of the noise generator.
    input_limits : per-input ``(low, high)`` limits (default: the plant's ``input_limits``;
        limits given here, or an OnlineController's, must lie inside the plant's).
    deadline : seconds per step for the design (default: the ``controller``'s).
    history : see :class:`~efuzzy.online.OnlineController` (default True: :attr:`log`).
    """

    def __init__(
        self,
        plant: Plant,
        learner: Learner | OnlineController,
        controller: PDCController | None = None,
        control: tuple[int, int] | None = (500, 600),
        x0: Any = None,
        setpoint: Any = None,
        measurement_noise: float = 0.0,
        process_noise: float = 0.0,
        seed: int = 0,
        on_invalid: str = "raise",
        reference: Any = None,
        tracking: str = "feedforward",
        *,
        input_limits: Any = None,
        deadline: float | None = None,
        history: Any = True,
    ) -> None:
        if not isinstance(plant, Plant):
            raise ValidationError(f"plant must be an efuzzy Plant, got {type(plant).__name__}")
        check_plant(plant)
        if controller is not None and not isinstance(controller, PDCController):
            raise ValidationError(
                f"controller must be a PDCController or None, got {type(controller).__name__}")
        n, m = plant.n_states, plant.n_inputs
        if isinstance(learner, OnlineController):
            own = {"controller": controller, "setpoint": setpoint, "reference": reference,
                   "input_limits": input_limits, "deadline": deadline}
            given = [name for name, value in own.items() if value is not None]
            given += [name for name, value, default in (
                ("on_invalid", on_invalid, "raise"), ("tracking", tracking, "feedforward"))
                if value != default]
            if given:
                raise ValidationError(
                    f"{', '.join(given)}: these belong to the OnlineController given as "
                    "learner; set them there")
            online = learner
        elif isinstance(learner, Learner):
            limits = plant.input_limits if input_limits is None else input_limits
            online = OnlineController(
                learner, None if controller is None else controller.designer,
                None if controller is None else controller.solver,
                setpoint=setpoint, input_limits=limits,
                deadline=deadline if controller is None or deadline is not None
                else controller.deadline,
                fallback="relax" if controller is None else controller.fallback,
                unexplored="nearest" if controller is None else controller.unexplored,
                on_invalid=on_invalid, reference=reference, tracking=tracking, n_states=n,
                n_inputs=m, history=history)
        else:
            raise ValidationError(
                f"learner must be an efuzzy Learner or an OnlineController, got "
                f"{type(learner).__name__}")
        if (online.n_states, online.n_inputs) != (n, m):
            raise ValidationError(
                f"the controller has {online.n_states} states and {online.n_inputs} inputs, "
                f"the plant {n} and {m}")
        _check_within(plant, online.input_limits)
        self.plant, self.online = plant, online
        self.k_on, self.k_off = check_window(control)
        self.x = as_vector("x0", plant.x0 if x0 is None else x0, n)
        self.measurement_noise = check_range("measurement_noise", measurement_noise, 0.0)
        self.process_noise = check_range("process_noise", process_noise, 0.0)
        self._rng = np.random.default_rng(check_int("seed", seed, 0))
        self.k = 0

    # the controller's state, under the names the loop has always had
    @property
    def learner(self) -> Learner:
        return self.online.learner

    @property
    def controller(self) -> PDCController | None:
        return self.online.controller

    @property
    def setpoint(self) -> np.ndarray:
        return self.online.setpoint

    @property
    def reference(self) -> Any:
        return self.online.reference

    @property
    def skipped(self) -> int:
        return self.online.skipped

    @property
    def log(self) -> Any:
        """The controller's log (:attr:`efuzzy.online.OnlineController.log`)."""
        return self.online.log

    def origin(self, k: int) -> np.ndarray:
        """Origin of the learner's coordinates at step ``k`` (``r(k)`` when shifting)."""
        return self.online.origin(k)

    def in_window(self, k: int) -> bool:
        return self.k_on <= k < self.k_off

    def _measure(self) -> np.ndarray:
        y = plant_output(self.plant, "measure", self.k, self.plant.measure(self.k, self.x))
        if self.measurement_noise:
            y = y + self._rng.normal(0.0, self.measurement_noise, y.shape)
        return y

    def step(self) -> dict[str, Any]:
        """Advance one step; return the step's record (state, input, design, estimate).

        If the plant's update raises (or diverges), the step's row leaves the log and the loop
        stays at step ``k``; the learner keeps what it learnt from the step's measurement.
        """
        k, x, online = self.k, self.x, self.online
        control = online.controller is not None and self.in_window(k)
        u = online.step(self._measure(), control, state=x)
        record = online.last
        try:
            x_next = plant_output(self.plant, "step", k, self.plant.step(k, x, u))
        except Exception:  # the plant ends the run itself (an episode end) or fails
            online.retract()
            raise
        if not largest_magnitude(x_next) < DIVERGENCE_BOUND:  # also for NaN
            online.retract()
            raise DivergenceError(
                f"the plant state x(k={k + 1}) = {x_next} must be finite and below "
                f"{DIVERGENCE_BOUND:g} in magnitude: the plant diverged")
        if self.process_noise:
            x_next = x_next + self._rng.normal(0.0, self.process_noise, x_next.shape)
        self.x = x_next
        self.k = k + 1
        return record

    def finish(self) -> None:
        """Let the learner learn the transition into the current state (no step is taken);
        the one-step prediction protocol ends its stream with it."""
        self.online.learn(self._measure())
