"""efuzzy: evolving fuzzy state-space learning and LMI-certified online control.

The public surface: :func:`make` (configured plug-ins by registry name), :func:`simulate`
(the closed loop of Fig. 1), :class:`OnlineController` (the same loop driven by the user's own
code, one sample at a time; :meth:`OnlineController.save` / :meth:`OnlineController.load`),
:func:`load_policy` (a saved certified law, numpy only), :func:`learn_log` (learn from a
recorded log), :class:`Study` / :func:`load` / :func:`run_study` (study files), the four
interfaces (:class:`Plant`, :class:`Learner`, :class:`Designer`, :class:`Solver`) and the
value types that cross them.

``import efuzzy`` imports only numpy and the error types: every other name is imported on
first use (module ``__getattr__``), so ``efuzzy.load_policy`` runs without the design,
data-frame and plotting stacks.
"""

from importlib import import_module
from typing import TYPE_CHECKING, Any

from .errors import (
    ConfigError,
    DivergenceError,
    EfuzzyError,
    PluginNotFoundError,
    StateError,
    ValidationError,
)

if TYPE_CHECKING:  # what the lazy names below resolve to (for type checkers and the docs)
    from .designer import Designer
    from .learner import Learner
    from .logs import LogResult, learn_log
    from .online import OnlineController
    from .plant import Plant
    from .policy import Policy, load_policy
    from .registry import get, list_plugins, make
    from .simulation import SimulationResult, simulate
    from .solver import Solver
    from .types import Design, RuleBase, Solution, Status

__version__ = "0.1.0"

#: Public name -> the module it lives in (imported on first use).
_LAZY = {
    "Design": "types", "RuleBase": "types", "Solution": "types", "Status": "types",
    "Designer": "designer", "Learner": "learner", "Plant": "plant", "Solver": "solver",
    "OnlineController": "online", "SimulationResult": "simulation", "simulate": "simulation",
    "get": "registry", "list_plugins": "registry", "make": "registry",
    "Policy": "policy", "load_policy": "policy",
    "LogResult": "logs", "learn_log": "logs",
    "Study": "study", "load": "study", "run_study": "study",
}

__all__ = [
    "ConfigError", "Design", "Designer", "DivergenceError", "EfuzzyError", "Learner",
    "LogResult", "OnlineController", "Plant", "PluginNotFoundError", "Policy", "RuleBase",
    "SimulationResult", "Solution", "Solver", "StateError", "Status", "Study",
    "ValidationError", "get", "learn_log", "list_plugins", "load", "load_policy", "make",
    "run_study", "simulate",
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is not None:
        value = getattr(import_module(f"{__name__}.{module}"), name)
        globals()[name] = value
        return value
    if name.startswith("__"):
        raise AttributeError(f"module 'efuzzy' has no attribute {name!r}")
    try:  # a submodule, e.g. efuzzy.plants
        return import_module(f"{__name__}.{name}")
    except ModuleNotFoundError as exc:
        if exc.name != f"{__name__}.{name}":
            raise
    raise AttributeError(f"module 'efuzzy' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
