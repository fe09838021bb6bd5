"""Backend-neutral LMI problems (the Designer -> Solver contract) and their certificate.

* :class:`LMIProblem` / :class:`LMIStructure` -- the standard form every solver consumes
  (:mod:`efuzzy.lmi.problem`), in the svec layout of :mod:`efuzzy.lmi.svec`;
* :mod:`efuzzy.lmi.template` -- block families compiled once and instantiated per design;
* :mod:`efuzzy.lmi.certificate` -- the backend-free eigenvalue check of a solution.
"""

from .certificate import Certificate, check
from .problem import LMIProblem, LMIStructure, VariableBlock
from .template import Binding, BlockFamily, TemplateProblem

__all__ = [
    "Binding", "BlockFamily", "Certificate", "LMIProblem", "LMIStructure", "TemplateProblem",
    "VariableBlock", "check",
]
