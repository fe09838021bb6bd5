"""Plug-in discovery through entry points (modelled on xarray's backend plugins).

Four groups, one per interface: ``efuzzy.plants``, ``efuzzy.learners``, ``efuzzy.designers``,
``efuzzy.solvers``. efuzzy's own built-ins register through the same entry points a third party
uses (see ``pyproject.toml``). A plug-in is imported only when it is named (or when every
plug-in is listed); one that fails to import, or is not of its group's interface, produces a
:class:`PluginWarning` naming it and the error, and is left out; it never crashes discovery.

:func:`make` is the one place that turns a name, class or instance into a usable plug-in: it
checks the group's interface (:data:`INTERFACES`), the plug-in's availability here
(:meth:`~efuzzy.base.Component.available`, e.g. a solver whose package or licence is missing)
and the constructor parameters, so callers need not check again.

>>> import efuzzy
>>> plant = efuzzy.make("plant", "henon", alpha=1.4)
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass
from importlib import metadata
from typing import Any

from ._validation import did_you_mean
from .base import Availability, Component
from .designer import Designer
from .errors import PluginNotFoundError, ValidationError
from .learner import Learner
from .plant import Plant
from .solver import Solver

__all__ = ["GROUPS", "INTERFACES", "PluginInfo", "PluginWarning", "availability", "get", "make",
           "list_plugins", "names", "refresh", "registered_name"]

#: Short group names accepted by :func:`make` / :func:`get`, and their entry-point groups.
GROUPS: dict[str, str] = {
    "plant": "efuzzy.plants",
    "learner": "efuzzy.learners",
    "designer": "efuzzy.designers",
    "solver": "efuzzy.solvers",
}

#: The interface every plug-in of a group implements.
INTERFACES: dict[str, type[Component]] = {
    "plant": Plant, "learner": Learner, "designer": Designer, "solver": Solver,
}


class PluginWarning(UserWarning):
    """A registered plug-in could not be loaded."""


@dataclass(frozen=True)
class PluginInfo:
    """One registered plug-in: where it comes from, whether it loaded and is usable here."""

    group: str
    name: str
    target: str
    origin: str
    cls: type | None
    error: str = ""
    status: Availability = Availability(True)

    @property
    def loaded(self) -> bool:
        return self.cls is not None

    @property
    def available(self) -> bool:
        """Loaded, and usable here (see :meth:`~efuzzy.base.Component.available`)."""
        return self.loaded and bool(self.status)


def _group(group: str) -> str:
    if not isinstance(group, str) or group not in GROUPS:
        hint = did_you_mean(group, GROUPS) if isinstance(group, str) else ""
        raise ValidationError(
            f"group must be one of {', '.join(map(repr, GROUPS))}; got {group!r}{hint}"
        )
    return group


@functools.cache
def _entry_points(group: str) -> dict[str, metadata.EntryPoint]:
    """The registered entry points of ``group`` by name (none imported yet)."""
    found = sorted(metadata.entry_points(group=GROUPS[group]), key=lambda e: e.name)
    return {ep.name: ep for ep in found}


def availability(cls: type) -> Availability:
    """``cls.available()`` as an :class:`~efuzzy.base.Availability` (a plug-in answering a
    bare bool, or raising, gets a reason saying so)."""
    try:
        found = cls.available()
    except Exception as exc:  # noqa: BLE001 - a failing check means "not usable here"
        return Availability(False, f"{cls.__name__}.available() raised "
                            f"{type(exc).__name__}: {exc}")
    if isinstance(found, Availability):
        return found
    return Availability(True) if found else Availability(
        False, f"{cls.__name__}.available() returned {found!r}")


@functools.cache
def _load(group: str, name: str) -> PluginInfo:
    ep = _entry_points(group)[name]
    dist = getattr(ep, "dist", None)
    origin = f"{dist.metadata['Name']} {dist.version}" if dist is not None else "unknown"
    kind = INTERFACES[group]
    try:
        cls = ep.load()
        if not (isinstance(cls, type) and issubclass(cls, kind)):
            raise TypeError(f"{ep.value} is not a subclass of efuzzy.{kind.__name__}")
    except Exception as exc:  # noqa: BLE001 - a broken plug-in must not break discovery
        warnings.warn(
            f"efuzzy {group} plug-in {name!r} ({ep.value}, from {origin}) failed to load and "
            f"is skipped: {type(exc).__name__}: {exc}",
            PluginWarning,
            stacklevel=3,
        )
        return PluginInfo(group, name, ep.value, origin, None, repr(exc))
    if not cls.__dict__.get("name"):
        cls.name = name
    return PluginInfo(group, name, ep.value, origin, cls, status=availability(cls))


def refresh() -> None:
    """Forget discovered plug-ins (after installing one in a running interpreter)."""
    _entry_points.cache_clear()
    _load.cache_clear()


def list_plugins(group: str | None = None) -> list[PluginInfo]:
    """Every registered plug-in, loaded or broken, sorted by group then name."""
    groups = [_group(group)] if group else list(GROUPS)
    return [_load(g, name) for g in groups for name in _entry_points(g)]


def names(group: str) -> list[str]:
    """Names of the plug-ins of ``group`` that loaded (usable here or not)."""
    return [info.name for info in list_plugins(group) if info.loaded]


def registered_name(group: str, cls: type) -> str | None:
    """The registry name under which ``cls`` itself is registered in ``group`` (its entry
    point targets ``module:qualname``), or None; a subclass of a registered class is not
    registered. Nothing is imported."""
    target = f"{cls.__module__}:{cls.__qualname__}"
    found = [name for name, ep in _entry_points(_group(group)).items() if ep.value == target]
    return found[0] if found else None


def get(group: str, name_or_class: str | type) -> type:
    """Resolve a plug-in class by registry name, or pass a class through unchanged."""
    _group(group)
    if isinstance(name_or_class, type):
        return name_or_class
    if not isinstance(name_or_class, str):
        raise ValidationError(
            f"{group} must be a registry name or a class, got {name_or_class!r}"
        )
    if name_or_class not in _entry_points(group):
        usable = [info.name for info in list_plugins(group) if info.available]
        raise PluginNotFoundError(
            f"no {group} plug-in named {name_or_class!r}"
            f"{did_you_mean(name_or_class, _entry_points(group))}; "
            f"available: {', '.join(usable) or 'none'}"
        )
    info = _load(group, name_or_class)
    if info.cls is None:
        raise PluginNotFoundError(
            f"{group} plug-in {name_or_class!r} is registered but failed to load: {info.error}"
        )
    return info.cls


def _usable_class(group: str, cls: type, what: str) -> type[Component]:
    """``cls``, checked to implement the group's interface and to be usable here."""
    kind = INTERFACES[group]
    if not (isinstance(cls, type) and issubclass(cls, kind)):
        raise ValidationError(
            f"{group} must be an efuzzy {kind.__name__} (an instance, a subclass or a registry "
            f"name), got {what}"
        )
    status = availability(cls)
    if not status:
        label = f"{cls.name!r} ({cls.__name__})" if cls.name else cls.__name__
        raise PluginNotFoundError(
            f"{group} plug-in {label} is not available here: {status.reason}"
        )
    return cls


def make(group: str, name_or_obj: str | type | Component, **params: Any) -> Component:
    """A configured, usable instance of the group's interface from a registry name, a class
    or an instance.

    An instance is returned as is (``params`` must then be empty). Raises
    :class:`~efuzzy.errors.ValidationError` for an object that is not of the group's
    interface (:data:`INTERFACES`) or an unknown parameter (the valid ones are named), and
    :class:`~efuzzy.errors.PluginNotFoundError` for an unknown name or a plug-in that is not
    available here (with the reason).
    """
    _group(group)
    if not isinstance(name_or_obj, (str, type)):
        _usable_class(group, type(name_or_obj),
                      f"{name_or_obj!r:.100} (a {type(name_or_obj).__name__})")
        if params:
            raise ValidationError(
                f"parameters {sorted(params)} given together with a {group} instance; "
                "pass a registry name or a class to configure it"
            )
        return name_or_obj
    cls = get(group, name_or_obj)
    _usable_class(group, cls, f"the class {cls.__module__}.{cls.__qualname__}")
    valid = cls._param_names()
    unknown = sorted(set(params) - set(valid))
    if unknown:
        hints = [f"{key!r}{did_you_mean(key, valid)}" for key in unknown]
        raise ValidationError(
            f"unknown parameter(s) {', '.join(hints)} for {group} {cls.__name__}; "
            f"valid: {', '.join(valid) or 'none'}"
        )
    return cls(**params)
