"""Plug-in discovery through entry points (modelled on xarray's backend plugins).

Four groups, one per interface: ``efuzzy.plants``, ``efuzzy.learners``, ``efuzzy.designers``,
``efuzzy.solvers``. efuzzy's own built-ins register through the same entry points a third party
uses (see ``pyproject.toml``). A plug-in that fails to import produces a :class:`PluginWarning`
naming it and the error, and is left out; it never crashes discovery.

>>> import efuzzy
>>> plant = efuzzy.make("plant", "henon", alpha=1.4)
"""

from __future__ import annotations

import difflib
import functools
import warnings
from dataclasses import dataclass
from importlib import metadata
from typing import Any

from .base import Component
from .errors import PluginNotFoundError, ValidationError

__all__ = ["GROUPS", "PluginInfo", "PluginWarning", "get", "make", "list_plugins", "refresh"]

#: Short group names accepted by :func:`make` / :func:`get`, and their entry-point groups.
GROUPS: dict[str, str] = {
    "plant": "efuzzy.plants",
    "learner": "efuzzy.learners",
    "designer": "efuzzy.designers",
    "solver": "efuzzy.solvers",
}


class PluginWarning(UserWarning):
    """A registered plug-in could not be loaded."""


@dataclass(frozen=True)
class PluginInfo:
    """One registered plug-in: where it comes from and whether it loaded."""

    group: str
    name: str
    target: str
    origin: str
    cls: type | None
    error: str = ""

    @property
    def loaded(self) -> bool:
        return self.cls is not None


def _group(group: str) -> str:
    if not isinstance(group, str):
        raise ValidationError(f"group must be one of {', '.join(map(repr, GROUPS))}; got "
                              f"{group!r}")
    if group not in GROUPS:
        close = difflib.get_close_matches(group, GROUPS, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ValidationError(
            f"group must be one of {', '.join(map(repr, GROUPS))}; got {group!r}{hint}"
        )
    return group


@functools.cache
def _discover(group: str) -> dict[str, PluginInfo]:
    found: dict[str, PluginInfo] = {}
    for ep in sorted(metadata.entry_points(group=GROUPS[group]), key=lambda e: e.name):
        dist = getattr(ep, "dist", None)
        origin = f"{dist.metadata['Name']} {dist.version}" if dist is not None else "unknown"
        try:
            cls = ep.load()
        except Exception as exc:  # noqa: BLE001 - a broken plug-in must not break discovery
            warnings.warn(
                f"efuzzy {group} plug-in {ep.name!r} ({ep.value}, from {origin}) failed to "
                f"load and is skipped: {type(exc).__name__}: {exc}",
                PluginWarning,
                stacklevel=2,
            )
            found[ep.name] = PluginInfo(group, ep.name, ep.value, origin, None, repr(exc))
            continue
        if isinstance(cls, type) and issubclass(cls, Component) and not cls.__dict__.get("name"):
            cls.name = ep.name
        found[ep.name] = PluginInfo(group, ep.name, ep.value, origin, cls)
    return found


def refresh() -> None:
    """Forget discovered plug-ins (after installing one in a running interpreter)."""
    _discover.cache_clear()


def list_plugins(group: str | None = None) -> list[PluginInfo]:
    """Every registered plug-in, loaded or broken, sorted by group then name."""
    groups = [_group(group)] if group else list(GROUPS)
    return [info for g in groups for info in _discover(g).values()]


def names(group: str) -> list[str]:
    """Names of the plug-ins of ``group`` that loaded."""
    return [n for n, info in _discover(_group(group)).items() if info.loaded]


def get(group: str, name_or_class: str | type) -> type:
    """Resolve a plug-in class by registry name, or pass a class through unchanged."""
    _group(group)
    if isinstance(name_or_class, type):
        return name_or_class
    if not isinstance(name_or_class, str):
        raise ValidationError(
            f"{group} must be a registry name or a class, got {name_or_class!r}"
        )
    plugins = _discover(group)
    info = plugins.get(name_or_class)
    if info is None:
        close = difflib.get_close_matches(name_or_class, list(plugins), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise PluginNotFoundError(
            f"no {group} plug-in named {name_or_class!r}{hint} "
            f"(available: {', '.join(names(group)) or 'none'})"
        )
    if info.cls is None:
        raise PluginNotFoundError(
            f"{group} plug-in {name_or_class!r} is registered but failed to load: {info.error}"
        )
    return info.cls


def make(group: str, name_or_obj: str | type | Component, **params: Any) -> Component:
    """A configured instance from a registry name, a class, or an instance.

    An instance is returned as is (``params`` must then be empty). Unknown parameters are
    rejected with the valid ones named.
    """
    if isinstance(name_or_obj, Component):
        if params:
            raise ValidationError(
                f"parameters {sorted(params)} given together with a {group} instance; "
                "pass a registry name or a class to configure it"
            )
        return name_or_obj
    cls = get(group, name_or_obj)
    valid = cls._param_names() if issubclass(cls, Component) else None
    if valid is not None:
        unknown = sorted(set(params) - set(valid))
        if unknown:
            hints = []
            for key in unknown:
                close = difflib.get_close_matches(key, valid, n=1)
                hints.append(f"{key!r}" + (f" (did you mean {close[0]!r}?)" if close else ""))
            raise ValidationError(
                f"unknown parameter(s) {', '.join(hints)} for {group} {cls.__name__}; "
                f"valid: {', '.join(valid) or 'none'}"
            )
    return cls(**params)
