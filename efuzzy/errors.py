"""Exception types raised at efuzzy's public boundary.

Every error efuzzy raises on purpose derives from :class:`EfuzzyError`, so a caller can catch
the library's own failures without catching programming errors.
"""

from __future__ import annotations

__all__ = [
    "EfuzzyError", "ValidationError", "ConfigError", "PluginNotFoundError", "DivergenceError",
    "StateError",
]


class EfuzzyError(Exception):
    """Base class of every error raised deliberately by efuzzy."""


class ValidationError(EfuzzyError, ValueError):
    """An argument has the wrong type, shape, value or range.

    The message names the argument, the value given and what would be valid.
    """


class ConfigError(EfuzzyError, ValueError):
    """A study file or configuration mapping is malformed (unknown keys, bad values)."""


class PluginNotFoundError(EfuzzyError, LookupError):
    """No plugin of that name is registered in the requested group."""


class DivergenceError(EfuzzyError, FloatingPointError):
    """A simulated plant's state became non-finite (the run cannot go on)."""


class StateError(ValidationError):
    """A saved state cannot be written or read back: a learner or setting that cannot be
    saved, or a state file that is missing, truncated, tampered with or of another format
    version (:mod:`efuzzy.state`).

    The message names the file or entry and what is wrong with it.
    """
