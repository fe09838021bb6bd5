"""Saving an :class:`~efuzzy.online.OnlineController` and resuming it after a restart.

:func:`save_controller` (``ctl.save(path)``) writes a state directory (:mod:`efuzzy.state`:
versioned JSON plus an ``.npz``, atomic, checksummed) with four sections:

``config``
    the learner, designer and solver by registry name with their constructor parameters
    (``{"group", "name", "class", "params"}``; ``name`` is None for a class that is not
    registered, which must then be given again to :func:`load_controller`), ``on_invalid``,
    ``deadline``, ``n_states`` (None before the first measurement), ``n_inputs`` and whether
    a setpoint was given.
``learner``
    :meth:`~efuzzy.learner.Learner.state_dict`: its JSON values here, its arrays as
    ``learner.<name>`` (for SS-FBeM: granules, local models, RLS covariances, initial
    traces, revisions, counters).
``loop``
    the step ``k``, the counters (``skipped``, ``saturated_steps``, ``deadline_misses``)
    and whether a previous sample is pending, with the arrays ``loop.prev_e``,
    ``loop.prev_u`` (the sample the next step learns the transition from) and
    ``loop.last_u``, ``loop.last_u_linear`` (the input held over a skipped measurement).
``law``
    the PDC law as the controller applies it (:mod:`efuzzy.policy`): the rule base, the
    certified gains with the model revision each was designed for, its certificate margin
    and whether it bounds the input, the fallback and ``unexplored`` rules, the input
    limits, the setpoint or the reference (a constant, samples or a sinusoid; a callable
    reference cannot be saved and must be given again when loading). The frozen policy
    (:func:`efuzzy.load_policy`) reads this section alone.

:func:`load_controller` (``OnlineController.load(path)``) checks every section, rebuilds the
learner from its parameters and state, checks that its rule base is the saved one bit for
bit, restores the gains, and returns a controller whose next :meth:`step` gives the input
the uninterrupted controller would have given, bit for bit. That holds for designers and
solvers whose design depends only on the rule base (every built-in one with its default
options; a designer with ``reuse=True`` keeps earlier solutions in memory, which are not
saved) and as long as no deadline is missed (a miss depends on the machine's speed). The log
(:attr:`~efuzzy.online.OnlineController.log`) is not part of the state: the loaded
controller starts a new one, numbered from the saved ``k``.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from ._validation import check_choice
from .errors import StateError, ValidationError
from .learner import Learner
from .online import ON_INVALID, OnlineController
from .policy import decode_law, encode_law
from .reference import Reference
from .registry import get, make
from .state import StateReader, component_json, from_json, read_state, to_json, write_state

__all__ = ["save_controller", "load_controller"]

_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def _split(state: dict[str, Any], prefix: str) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """A state dict as (JSON values, arrays named ``prefix.key``)."""
    values, arrays = {}, {}
    for key, value in state.items():
        if not isinstance(key, str) or not _KEY.fullmatch(key):
            raise StateError(f"{prefix} state: entry name {key!r} is not an identifier")
        if isinstance(value, np.ndarray):
            arrays[f"{prefix}.{key}"] = value
        else:
            values[key] = to_json(value, f"{prefix} state entry {key!r}")
    return values, arrays


def save_controller(ctl: OnlineController, path: str | os.PathLike) -> Path:
    """Write ``ctl``'s state to the directory ``path`` (module docstring); return it.

    Raises
    ------
    StateError
        A learner that does not support saving, a parameter that cannot be saved, gains
        without a recorded margin, a membership family that cannot be saved. Nothing is
        written then, and the previous state at ``path`` (if any) is kept.
    """
    controller = ctl.controller
    learner_values, arrays = _split(ctl.learner.state_dict(), "learner")
    config = {
        "learner": component_json(ctl.learner, "learner"),
        "designer": None if controller is None else component_json(controller.designer,
                                                                   "designer"),
        "solver": None if ctl.solver is None else component_json(ctl.solver, "solver"),
        "on_invalid": ctl.on_invalid,
        "deadline": None if controller is None else controller.deadline,
        "n_states": ctl.n_states, "n_inputs": ctl.n_inputs,
        "setpoint": ctl._setpoint_arg is not None,
    }
    law, law_arrays = encode_law(
        ctl.learner.rule_base(), None if controller is None else controller.state_dict(),
        n_states=ctl.n_states, n_inputs=ctl.n_inputs, setpoint=ctl.setpoint,
        input_limits=ctl.input_limits, fallback=ctl.fallback, unexplored=ctl.unexplored,
        reference=ctl.reference, tracking=ctl.tracking)
    arrays.update(law_arrays)
    prev = ctl._prev
    loop = {"k": ctl.k, "skipped": ctl.skipped, "saturated_steps": ctl.saturated_steps,
            "deadline_misses": ctl.deadline_misses, "previous": prev is not None}
    if prev is not None:
        arrays["loop.prev_e"], arrays["loop.prev_u"] = prev
    arrays["loop.last_u"], arrays["loop.last_u_linear"] = ctl._last
    body = {"kind": "online-controller", "config": config, "learner": learner_values,
            "loop": loop, "law": law}
    from . import __version__

    body["efuzzy_version"] = __version__
    return write_state(path, body, arrays)


def _plugin(spec: Any, group: str, override: Any) -> Any:
    """The saved plug-in of ``group`` (or ``override``: False for none)."""
    if override is False:
        return None
    if override is not None:
        return make(group, override)
    if spec is None:
        return None
    name = spec.get("name") if isinstance(spec, dict) else None
    if not name:
        label = spec.get("class") if isinstance(spec, dict) else spec
        raise StateError(f"the saved {group} {label!r} is not a registered plug-in: pass "
                         f"{group}=... (an instance, class or registry name) to load")
    return make(group, name, **from_json(spec.get("params", {}), f"{group} parameters"))


def _learner(spec: Any, values: Any, arrays: dict[str, np.ndarray], override: Any) -> Learner:
    if not isinstance(spec, dict) or not isinstance(values, dict):
        raise StateError("the state's config.learner and learner sections must be objects")
    if override is not None:
        if not (isinstance(override, (str, type))):
            raise ValidationError(
                f"learner must be a Learner class or registry name to rebuild the saved learner "
                f"with, got {type(override).__name__}")
        cls = get("learner", override)
    elif spec.get("name"):
        cls = get("learner", spec["name"])
    else:
        raise StateError(f"the saved learner {spec.get('class')!r} is not a registered plug-in: "
                         "pass learner=... (its class) to load")
    if not (isinstance(cls, type) and issubclass(cls, Learner)):
        raise ValidationError(f"learner must be an efuzzy Learner class, got {cls!r}")
    state = {key: from_json(value, f"learner state entry {key!r}")
             for key, value in values.items()}
    head = "learner."
    for key, value in arrays.items():
        if key.startswith(head):
            if key[len(head):] in state:
                raise StateError(f"learner state entry {key[len(head):]!r} is saved twice")
            state[key[len(head):]] = value
    params = from_json(spec.get("params", {}), "learner parameters")
    try:
        return cls.from_state(state, **params)
    except StateError:
        raise
    except (TypeError, ValidationError) as exc:
        raise StateError(f"the saved learner parameters are not valid for {cls.__name__}: "
                         f"{exc}") from None


def load_controller(
    path: str | os.PathLike, *, learner: Any = None, designer: Any = None, solver: Any = None,
    deadline: float | bool | None = None, on_invalid: str | None = None, reference: Any = None,
    history: Any = True,
) -> OnlineController:
    """The controller saved at ``path``, ready to go on (module docstring).

    Parameters
    ----------
    path : the state directory (or its ``state.json``).
    learner : a Learner class or registry name to rebuild the saved learner with (needed
        for a class that is not registered; its parameters and state are the saved ones).
    designer, solver : instance, class or registry name replacing the saved one, False for
        none (learn only; the designer's default solver), or None to keep the saved one.
        The saved gains are kept: they were certified for the rules' models, and a rule is
        redesigned (with the new designer) when its model changes.
    deadline : seconds per step for the design replacing the saved one, False for none, or
        None to keep the saved one.
    on_invalid : ``"raise"`` or ``"skip"``, or None to keep the saved policy.
    reference : the reference to follow, for a state saved with a callable reference
        (which cannot be saved).
    history : the new log (:class:`~efuzzy.online.OnlineController`'s ``history``).

    Raises
    ------
    StateError
        A missing, truncated, tampered or wrong-version state, a section that does not
        pass its checks, a learner whose restored rule base is not the saved one.
    """
    manifest, arrays = read_state(path)
    if manifest.get("kind") != "online-controller":
        raise StateError(f"the state at {str(path)!r} is not an OnlineController's (kind "
                         f"{manifest.get('kind')!r})")
    if reference is not None and not isinstance(reference, Reference):
        raise ValidationError(f"reference must be an efuzzy Reference, got "
                              f"{type(reference).__name__}")
    config = manifest.get("config")
    if not isinstance(config, dict):
        raise StateError("the state's config section must be an object")
    cfg = StateReader(config, "saved config")
    saved_on_invalid = cfg.choice("on_invalid", ON_INVALID)
    n_states, n_inputs = cfg.int("n_states", 1, optional=True), cfg.int("n_inputs", 1)
    given = cfg.value("setpoint")
    saved_deadline = cfg.value("deadline")
    specs = {group: cfg.value(group) for group in ("learner", "designer", "solver")}
    cfg.finish()
    law = decode_law(manifest.get("law"), arrays, reference)
    if (law["n_states"], law["n_inputs"]) != (n_states, n_inputs):
        raise StateError(f"the saved law has {law['n_states']} states and {law['n_inputs']} "
                         f"inputs; the saved config {n_states} and {n_inputs}")
    rebuilt = _learner(specs["learner"], manifest.get("learner"), arrays, learner)
    if not rebuilt.rule_base().equals(law["rule_base"]):
        raise StateError("the restored learner's rule base is not the saved one: the learner "
                         "state and the saved law disagree (tampered, or another learner "
                         "class)")
    loop = _loop(manifest.get("loop"), arrays, n_states, n_inputs)
    ctl = OnlineController(
        rebuilt, _plugin(specs["designer"], "designer", designer),
        _plugin(specs["solver"], "solver", solver),
        setpoint=law["setpoint"] if given else None, input_limits=law["input_limits"],
        deadline=saved_deadline if deadline is None else (None if deadline is False
                                                          else deadline),
        fallback=law["fallback"],
        on_invalid=saved_on_invalid if on_invalid is None else check_choice(
            "on_invalid", on_invalid, ON_INVALID),
        unexplored=law["unexplored"], reference=law["reference"], tracking=law["tracking"],
        n_states=n_states, n_inputs=n_inputs, history=history)
    if ctl.controller is not None:
        ctl.controller.load_state(law["gains"])
    ctl.k, ctl.skipped, ctl.saturated_steps, ctl.deadline_misses = loop["counters"]
    ctl._prev, ctl._last = loop["prev"], loop["last"]
    return ctl


def _loop(body: Any, arrays: dict[str, np.ndarray], n: int | None, m: int) -> dict[str, Any]:
    if not isinstance(body, dict):
        raise StateError("the state's loop section must be an object")
    r = StateReader(body, "saved loop")
    k = r.int("k")
    counters = (k, r.int("skipped", 0, k), r.int("saturated_steps", 0, k),
                r.int("deadline_misses", 0, k))
    previous = r.value("previous")
    r.finish()
    entries = StateReader({key[len("loop."):]: value for key, value in arrays.items()
                           if key.startswith("loop.")}, "saved loop (arrays)")
    prev = None
    if previous is True:
        if n is None:
            raise StateError("saved loop: a previous sample is pending but n_states is unknown")
        prev = (entries.array("prev_e", (n,)), entries.array("prev_u", (m,)))
    elif previous is not False:
        raise r.fail("previous", f"must be true or false, got {previous!r}")
    last = (entries.array("last_u", (m,)), entries.array("last_u_linear", (m,)))
    entries.finish()
    return {"counters": counters, "prev": prev, "last": last}
