"""efuzzy-duffing: a worked third-party efuzzy plugin.

It ships one plant (``duffing``, the Duffing map) and one designer (``pole-placement``), and
registers them through the ``efuzzy.plants`` and ``efuzzy.designers`` entry points in its
``pyproject.toml``. It imports only efuzzy's public API.
"""

from .designer import PolePlacement
from .plant import Duffing

__all__ = ["Duffing", "PolePlacement"]
