"""Built-in plants and the python-control adapter."""

from .adapters import IOSystemPlant, as_plant
from .henon import Henon

__all__ = ["Henon", "IOSystemPlant", "as_plant"]
