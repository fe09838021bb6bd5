"""python-control systems as efuzzy plants.

A ``control.NonlinearIOSystem`` with ``dt=True`` (or any discrete sample time) and a discrete
``control.StateSpace`` both expose python-control's update function
``dynamics(t, x, u, params)``, which returns the next state; :class:`IOSystemPlant` calls it
with ``t = k``.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

from ..errors import ValidationError
from ..plant import Plant, check_input_limits

__all__ = ["IOSystemPlant", "as_plant"]


class IOSystemPlant(Plant):
    """Wrap a discrete-time python-control system as a :class:`~efuzzy.plant.Plant`.

    Parameters
    ----------
    system : ``control.NonlinearIOSystem`` or ``control.StateSpace`` with a discrete ``dt``.
    x0 : initial state (python-control systems carry none; default zeros).
    params : passed to the system's update function.
    input_limits : the actuator's per-input ``(low, high)`` limits, or None
        (:attr:`efuzzy.plant.Plant.input_limits`).
    """

    def __init__(self, system: Any, x0: Any = None, params: dict | None = None,
                 input_limits: Any = None) -> None:
        import control

        if not isinstance(system, (control.NonlinearIOSystem, control.StateSpace)):
            raise ValidationError(
                "system must be a control.NonlinearIOSystem or control.StateSpace, "
                f"got {type(system).__name__}"
            )
        if not system.isdtime():
            raise ValidationError(
                f"system must be discrete-time (dt=True or dt>0), got dt={system.dt!r}"
            )
        self.system = system
        self.n_states = int(system.nstates)
        self.n_inputs = int(system.ninputs)
        self.params = params
        self.x0 = x0
        self.input_limits = None if input_limits is None else tuple(
            map(tuple, check_input_limits("input_limits", input_limits, self.n_inputs).tolist()))

    def __getstate__(self) -> dict[str, Any]:
        # python-control's StateSpace holds a lambda and does not pickle: keep its matrices
        state = dict(self.__dict__)
        import control

        if isinstance(self.system, control.StateSpace):
            sys = self.system
            state["system"] = ("StateSpace", sys.A, sys.B, sys.C, sys.D, sys.dt)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        system = state["system"]
        if isinstance(system, tuple) and system and system[0] == "StateSpace":
            import control

            state = {**state, "system": control.ss(*system[1:])}
        self.__dict__.update(state)

    def get_params(self) -> dict[str, Any]:
        return {"system": self.system, "x0": self._x0, "params": self.params,
                "input_limits": self.input_limits}

    def step(self, k: int, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        out = self.system.dynamics(k, x, u, self.params) if self.params else (
            self.system.dynamics(k, x, u)
        )
        return np.asarray(out, dtype=float).reshape(self.n_states)


def as_plant(obj: Any, **params: Any) -> Plant:
    """Coerce a registry name, class, plant instance, python-control system or gymnasium
    environment (:class:`~efuzzy.plants.gymnasium_env.GymnasiumPlant`, ``params`` such as
    ``state_map``) to a plant."""
    from ..registry import make

    if not isinstance(obj, (str, type, Plant)):
        gym = sys.modules.get("gymnasium")  # an environment means gymnasium is imported
        if gym is not None and isinstance(obj, gym.Env):
            from .gymnasium_env import GymnasiumPlant

            return GymnasiumPlant(obj, **params)
        import control

        if isinstance(obj, (control.NonlinearIOSystem, control.StateSpace)):
            return IOSystemPlant(obj, **params)

    return make("plant", obj, **params)
