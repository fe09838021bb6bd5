"""efuzzy: evolving fuzzy state-space learning and LMI-certified online control.

The public surface: :func:`make` (configured plug-ins by registry name), :func:`simulate`
(the closed loop of Fig. 1), the four interfaces (:class:`Plant`, :class:`Learner`,
:class:`Designer`, :class:`Solver`) and the value types that cross them.
"""

from .designer import Designer
from .errors import ConfigError, EfuzzyError, PluginNotFoundError, ValidationError
from .learner import Learner
from .plant import Plant
from .registry import get, list_plugins, make
from .simulation import SimulationResult, simulate
from .solver import Solver
from .types import Design, RuleBase, Solution, Status

__version__ = "0.1.0"

__all__ = [
    "ConfigError", "Design", "Designer", "EfuzzyError", "Learner", "Plant",
    "PluginNotFoundError", "RuleBase", "SimulationResult", "Solution", "Solver", "Status",
    "ValidationError", "get", "list_plugins", "make", "simulate",
]
