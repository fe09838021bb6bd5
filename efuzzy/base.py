"""Behaviour shared by every plug-in: parameters, cloning and test parameters.

Following scikit-learn and River, a component stores each constructor argument under the same
attribute name, so :meth:`Component.get_params` can read them back and :meth:`clone` can build
a fresh, unfitted copy. River's ``_unit_test_params`` convention lets each component declare
the parameter sets the conformance suite must exercise.
"""

from __future__ import annotations

import inspect
from collections.abc import Iterator
from typing import Any, ClassVar

import numpy as np

__all__ = ["Component"]


class Component:
    """Base class of plants, learners, designers and solvers."""

    #: Registry name, filled in by the registry for discovered plug-ins.
    name: ClassVar[str] = ""

    @classmethod
    def _param_names(cls) -> list[str]:
        sig = inspect.signature(cls.__init__)
        return [
            p.name
            for p in sig.parameters.values()
            if p.name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
        ]

    def get_params(self) -> dict[str, Any]:
        """Constructor parameters of this instance, by name."""
        return {name: getattr(self, name) for name in self._param_names()}

    def clone(self, **overrides: Any) -> Component:
        """A new, unfitted instance with the same parameters (and ``overrides``)."""
        params = self.get_params()
        params.update(overrides)
        return type(self)(**params)

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict[str, Any]]:
        """Parameter sets the conformance suite instantiates this component with."""
        yield {}

    def __repr__(self) -> str:
        parts = []
        for key, value in self.get_params().items():
            if isinstance(value, np.ndarray):
                value = value.tolist()
            parts.append(f"{key}={value!r}")
        return f"{type(self).__name__}({', '.join(parts)})"
