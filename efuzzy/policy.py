r"""The frozen policy: a saved certified PDC law applied without learning or design.

:func:`load_policy` reads the ``law`` section of a saved state
(:meth:`efuzzy.OnlineController.save`) and returns a :class:`Policy`, a callable
``u = policy(y)`` that applies eq. (controlest),

.. math::

    u = \operatorname{clip}\Big( \sum_i \mu^{ir}(e) \left( K^i e + u_0^i \right) \Big),
    \qquad e = y - x^*,

with the saved memberships (SS-FBeM's box granules, eqs. (exp), (sss), (boundc); Gaussian
clusters; one global rule), the saved certified gains and offsets, the saved fallback and
``unexplored`` rules, the setpoint ``x*`` and the input limits' clip. It is the law the
controller applied at the moment it was saved, through the same code
(:func:`efuzzy.law.pdc_input`): the same inputs, bit for bit, as that controller's PDC law
on that rule base. Nothing is learnt or designed any more: a rule whose model changed after
its gains were certified keeps those gains, and a rule that never had certified gains
follows the fallback (``"withhold"`` and ``"relax"`` leave it out, ``"keep"`` counts it
with zero gains).

With a saved reference ``r(k)`` (a constant, a table of samples or a sinusoid) the policy
takes the step too, ``policy(y, k)``, and applies the tracking law of
:mod:`efuzzy.controller`.

It imports numpy only (and the standard library): ``import efuzzy;
efuzzy.load_policy(path)`` pulls in neither cvxpy, clarabel, scipy, pandas, matplotlib nor
python-control, so the certified controller can run on a small machine.

The ``law`` section (format of :mod:`efuzzy.state`): JSON ``law = {n_states, n_inputs,
rule_base: {rules, n_states, n_inputs, estimate, membership: {family, scalars...}},
fallback, unexplored, tracking, reference}`` and the arrays ``law.a0`` (c, n), ``law.A``
(c, n, n), ``law.B`` (c, n, m), ``law.revision`` (c,), ``law.membership.<field>``,
``law.gains.K`` (r, m, n), ``law.gains.u0`` (r, m), ``law.gains.revision`` (r,) (-1: no
gains), ``law.gains.margin`` (r,), ``law.gains.input_bound`` (r,), ``law.setpoint`` (n,),
``law.input_limits`` (m, 2) (when given) and ``law.reference.<field>``. ``n_states`` and
``n_inputs`` are the controller's; the rule base has the same once it has rules.
"""

from __future__ import annotations

import inspect
import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from ._validation import _short, all_finite
from .errors import StateError, ValidationError
from .law import FALLBACKS, TRACKING, UNEXPLORED, pdc_input
from .memberships import BoxGranules, GaussianClusters, GlobalRule, Membership
from .plant import check_input_limits
from .reference import KINDS, Reference
from .state import StateReader, read_state
from .types import ESTIMATES, RuleBase

__all__ = ["Policy", "load_policy", "encode_law", "decode_law"]

#: Membership families a state can hold, and the shapes of their array fields.
FAMILIES: dict[str, tuple[type[Membership], dict[str, tuple[str, ...]]]] = {
    "box": (BoxGranules, {"lower": ("c", "n"), "upper": ("c", "n"), "offset": ("n",),
                          "scale": ("n",)}),
    "gaussian": (GaussianClusters, {"centers": ("c", "n"), "radii": ("c", "n"),
                                    "offset": ("n",), "scale": ("n",)}),
    "global": (GlobalRule, {}),
}
_GAINS = ("K", "u0", "revision", "margin", "input_bound")


class Policy:
    """A saved certified PDC law as a function ``u = policy(y)`` (module docstring).

    Made by :func:`load_policy`.

    Attributes
    ----------
    rule_base : the saved :class:`~efuzzy.types.RuleBase` (memberships and local models).
    K, u0 : (c, m, n) gains and (c, m) offsets per rule (zero for a rule without gains).
    certified : (c,) whether each rule has certified gains.
    margins : (c,) the certificate margin of each rule's gains (NaN without gains).
    setpoint : (n,) the equilibrium ``x*``. input_limits : (m, 2) array or None.
    fallback, unexplored : the saved rules for rules without gains and unexplored states.
    reference, tracking : the saved reference ``r(k)`` (or None) and how it is followed.
    n_states, n_inputs : the dimensions of ``y`` and ``u``.
    """

    def __init__(self, rule_base: RuleBase, gains: Mapping[str, np.ndarray], *,
                 setpoint: np.ndarray, input_limits: np.ndarray | None, fallback: str,
                 unexplored: str, reference: Reference | None = None,
                 tracking: str = "feedforward") -> None:
        c, n, m = rule_base.n_rules, rule_base.n_states, rule_base.n_inputs
        rows = gains["revision"].shape[0]
        self.rule_base = rule_base
        self._rev = np.full(c, -1, dtype=np.int64)
        self._rev[:rows] = gains["revision"]
        self.K, self.u0 = np.zeros((c, m, n)), np.zeros((c, m))
        self.K[:rows], self.u0[:rows] = gains["K"], gains["u0"]
        self.margins = np.full(c, np.nan)
        self.margins[:rows] = gains["margin"]
        self.certified = self._rev >= 0
        self.setpoint, self.input_limits = setpoint, input_limits
        self.fallback, self.unexplored = fallback, unexplored
        self.reference, self.tracking = reference, tracking
        self.n_states, self.n_inputs = n, m

    def __call__(self, y: Any, k: int | None = None) -> np.ndarray:
        """The input for measurement ``y`` (absolute coordinates), inside the limits.

        Parameters
        ----------
        y : (n_states,) finite measurement.
        k : the step; required with a saved reference, ignored otherwise.

        Raises
        ------
        ValidationError
            ``y`` of the wrong shape or not finite, or no ``k`` with a reference.
        """
        n = self.n_states
        if not (type(y) is np.ndarray and y.dtype == np.float64 and y.shape == (n,)):
            arr = None if y is None else np.asarray(y)
            if arr is None or arr.dtype.kind not in "iuf" or arr.shape != (n,):
                raise ValidationError(
                    f"y must be a real vector of shape ({n},), got {_short(y)}")
            y = arr.astype(float)
        if not all_finite(y):
            raise ValidationError(f"y must be finite, got {y.tolist()}")
        target = None
        origin = self.setpoint
        if self.reference is not None:
            if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
                raise ValidationError(
                    f"this policy follows a reference r(k): call it as policy(y, k) with the "
                    f"step k >= 0, got k={k!r}")
            if self.tracking == "shift":
                origin = self.reference(k)
            else:
                target = (self.reference(k), self.reference(k + 1))
        u, _ = pdc_input(self.rule_base, y - origin, self.K, self.u0, self._rev,
                         self.n_inputs, self.fallback, self.unexplored, target)
        if self.input_limits is not None:
            u = np.clip(u, self.input_limits[:, 0], self.input_limits[:, 1])
        return u

    def __repr__(self) -> str:
        return (f"Policy({self.rule_base.n_rules} rules ({self.rule_base.membership.family}), "
                f"{int(self.certified.sum())} with certified gains, n_states={self.n_states}, "
                f"n_inputs={self.n_inputs})")


# ------------------------------------------------------------------------ encoding
def _reference_json(reference: Reference | None,
                    arrays: dict[str, np.ndarray]) -> dict[str, Any] | None:
    if reference is None:
        return None
    kind = next((name for name, cls in KINDS.items() if type(reference) is cls), None)
    if kind is None:
        return {"kind": None, "class": type(reference).__qualname__}
    out: dict[str, Any] = {"kind": kind}
    for name in inspect.signature(KINDS[kind].__init__).parameters:
        if name == "self":
            continue
        value = getattr(reference, name)
        if isinstance(value, np.ndarray):
            arrays[f"law.reference.{name}"] = np.asarray(value, dtype=float)
        else:
            out[name] = value
    return out


def encode_law(rule_base: RuleBase, gains: Mapping[str, Any] | None, *,
               n_states: int | None, n_inputs: int, setpoint: np.ndarray | None,
               input_limits: np.ndarray | None, fallback: str, unexplored: str,
               reference: Reference | None, tracking: str,
               ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The ``law`` section (JSON, arrays) of a state: the rule base, the certified gains
    (:meth:`efuzzy.controller.PDCController.state_dict`, or None without a controller) and
    the law's settings (module docstring). ``n_states`` (None while unknown) and
    ``n_inputs`` are the controller's; a rule base with rules has the same.

    Raises
    ------
    StateError
        A membership family other than the three built-in ones.
    """
    membership = rule_base.membership
    family = membership.family
    if family not in FAMILIES or type(membership) is not FAMILIES[family][0]:
        raise StateError(f"the rule base's membership {type(membership).__name__} "
                         f"(family {family!r}) cannot be saved; a state holds "
                         f"{', '.join(FAMILIES)} memberships")
    arrays = {"law.a0": rule_base.a0, "law.A": rule_base.A, "law.B": rule_base.B,
              "law.revision": rule_base.revision}
    fields: dict[str, Any] = {"family": family}
    for name, value in membership.arrays().items():
        if isinstance(value, np.ndarray):
            arrays[f"law.membership.{name}"] = value
        else:
            fields[name] = value
    n, m = rule_base.n_states, rule_base.n_inputs
    if gains is None or not gains["revision"].size:  # no gains: shaped as the rule base
        gains = {"K": np.zeros((0, m, n)), "u0": np.zeros((0, m)),
                 "revision": np.zeros(0, np.int64), "margin": np.zeros(0),
                 "input_bound": np.zeros(0, bool)}
    arrays.update({f"law.gains.{key}": gains[key] for key in _GAINS})
    if setpoint is not None:
        arrays["law.setpoint"] = setpoint
    if input_limits is not None:
        arrays["law.input_limits"] = input_limits
    body = {"n_states": n_states, "n_inputs": n_inputs,
            "rule_base": {"rules": rule_base.n_rules, "n_states": n, "n_inputs": m,
                          "estimate": rule_base.estimate, "membership": fields},
            "fallback": fallback, "unexplored": unexplored, "tracking": tracking,
            "reference": _reference_json(reference, arrays)}
    return body, arrays


def _rule_base(spec: Any, entries: StateReader) -> RuleBase:
    """The saved rule base, checked."""
    if not isinstance(spec, dict):
        raise StateError(f"saved law: rule_base must be an object, got {_short(spec)}")
    meta = StateReader(spec, "saved law (rule_base)")
    c, n, m = meta.int("rules"), meta.int("n_states"), meta.int("n_inputs")
    estimate = meta.choice("estimate", ESTIMATES)
    fields = meta.value("membership")
    meta.finish()
    a0, A, B = (entries.array("a0", (c, n)), entries.array("A", (c, n, n)),
                entries.array("B", (c, n, m)))
    revision = entries.array("revision", (c,), "i", low=0)
    family = fields.get("family") if isinstance(fields, dict) else None
    if family not in FAMILIES:
        raise StateError(f"saved law: membership family {family!r} is not one of "
                         f"{', '.join(FAMILIES)}")
    cls, shapes = FAMILIES[family]
    params = {key: value for key, value in fields.items() if key != "family"}
    sizes = {"c": c, "n": n}
    for name, shape in shapes.items():
        params[name] = entries.array(f"membership.{name}", tuple(sizes[s] for s in shape))
    try:
        membership = cls(**params)
        membership.validate()
        return RuleBase(a0, A, B, revision, membership, estimate)
    except (TypeError, ValidationError) as exc:
        raise StateError(f"saved law: the {family} membership is not valid: {exc}") from None


def _reference(spec: Any, entries: StateReader, n: int) -> Reference | None:
    head = "reference."
    saved = {key[len(head):]: entries.value(key) for key in list(entries.state)
             if key.startswith(head)}
    if spec is None:
        return None
    if not isinstance(spec, dict) or spec.get("kind") not in KINDS:
        what = spec.get("class") if isinstance(spec, dict) else spec
        raise StateError(f"the saved law follows a reference {what!r} that cannot be saved "
                         "(a callable or a class of its own): pass reference=... to load it")
    params = {key: value for key, value in spec.items() if key != "kind"}
    params.update(saved)
    try:
        ref = KINDS[spec["kind"]](**params)
    except (TypeError, ValidationError) as exc:
        raise StateError(f"the saved reference of kind {spec['kind']!r} is not valid: "
                         f"{exc}") from None
    if ref.n_states != n:
        raise StateError(f"the saved reference has {ref.n_states} states; the law has {n}")
    return ref


def decode_law(body: Any, arrays: Mapping[str, np.ndarray],
               reference: Reference | None = None) -> dict[str, Any]:
    """The ``law`` section read back, checked: ``rule_base`` (a
    :class:`~efuzzy.types.RuleBase`), ``gains`` (the arrays of
    :meth:`efuzzy.controller.PDCController.state_dict` plus ``n``, ``m``), ``n_states``,
    ``n_inputs``, ``setpoint``, ``input_limits``, ``fallback``, ``unexplored``,
    ``reference``, ``tracking``.

    ``reference`` replaces the saved reference (one that could not be saved: a callable).

    Raises
    ------
    StateError
        Naming the entry: shapes that do not agree with the dimensions and the number of
        rules, non-finite values, negative revisions, granules out of order, bad limits or
        settings.
    """
    law = {key[len("law."):]: value for key, value in arrays.items() if key.startswith("law.")}
    if not isinstance(body, dict):
        raise StateError(f"the state's law section must be an object, got {_short(body)}")
    meta = StateReader(body, "saved law")
    n, m = meta.int("n_states", 1, optional=True), meta.int("n_inputs", 1)
    fallback, unexplored = meta.choice("fallback", FALLBACKS), meta.choice("unexplored", UNEXPLORED)
    tracking = meta.choice("tracking", TRACKING)
    spec, saved_reference = meta.value("rule_base"), meta.value("reference")
    meta.finish()
    entries = StateReader(law, "saved law (arrays)")
    rule_base = _rule_base(spec, entries)
    c = rule_base.n_rules
    if c and (rule_base.n_states, rule_base.n_inputs) != (n, m):
        raise StateError(f"saved law: the rule base has {rule_base.n_states} states and "
                         f"{rule_base.n_inputs} inputs; the controller {n} and {m}")
    gains = {"n": rule_base.n_states, "m": rule_base.n_inputs}
    gains["revision"] = entries.array("gains.revision", (None,), "i", low=-1)
    rows = gains["revision"].shape[0]
    if rows > c:
        raise entries.fail("gains.revision", f"has {rows} rules; the rule base has {c}")
    shape = (rows, gains["m"], gains["n"])
    gains["K"], gains["u0"] = entries.array("gains.K", shape), entries.array("gains.u0", shape[:2])
    gains["margin"] = entries.array("gains.margin", (rows,), finite=False)
    gains["input_bound"] = entries.array("gains.input_bound", (rows,), "b")
    setpoint = None
    if n is not None:
        setpoint = entries.array("setpoint", (n,)) if entries.has("setpoint") else np.zeros(n)
    limits = None
    if entries.has("input_limits"):
        try:
            limits = check_input_limits("input_limits", entries.array("input_limits", (m, 2)), m)
        except ValidationError as exc:
            raise StateError(f"saved law: {exc}") from None
    saved = _reference(saved_reference, entries, n) if reference is None else None
    entries.finish()
    return {"rule_base": rule_base, "gains": gains, "n_states": n, "n_inputs": m,
            "setpoint": setpoint, "input_limits": limits, "fallback": fallback,
            "unexplored": unexplored, "reference": saved if reference is None else reference,
            "tracking": tracking}


def load_policy(path: str | os.PathLike, *, reference: Any = None) -> Policy:
    """The certified PDC law saved at ``path`` (:meth:`efuzzy.OnlineController.save`), as
    a callable ``u = policy(y)`` (module docstring).

    Parameters
    ----------
    path : the state directory (or its ``state.json``).
    reference : a :class:`~efuzzy.reference.Reference` for a saved law that follows a
        reference which could not be saved (a callable); None otherwise.

    Raises
    ------
    StateError
        A missing, truncated, tampered or wrong-version state (:mod:`efuzzy.state`), a law
        that does not pass its checks, or one without any certified gains.
    """
    manifest, arrays = read_state(path)
    if reference is not None and not isinstance(reference, Reference):
        raise ValidationError(f"reference must be an efuzzy Reference, got "
                              f"{type(reference).__name__}")
    law = decode_law(manifest.get("law"), arrays, reference)
    gains = law.pop("gains")
    has = gains["revision"] >= 0
    if not has.any():
        raise StateError(f"the state at {str(path)!r} has no certified gains (saved without a "
                         "designer, or before any design): there is no law to apply")
    bad = np.flatnonzero(has & ~(np.isfinite(gains["margin"]) & (gains["margin"] >= 0.0)))
    if bad.size:
        raise StateError(f"saved law: the gains of rule(s) {bad.tolist()} have no finite, "
                         "non-negative certificate margin")
    del law["n_states"], law["n_inputs"]  # those of the rule base, which has rules
    return Policy(law.pop("rule_base"), gains, **law)
