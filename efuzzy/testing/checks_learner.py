"""Conformance checks every :class:`~efuzzy.learner.Learner` must pass (after River's
``check_estimator``).

:func:`learner_checks` returns ``(name, check)`` pairs; each check takes no argument, works on
clones of the given learner (which it never modifies) and raises :class:`AssertionError` with
a message saying what is wrong. The checks stream a Henon orbit with a small input excitation
(2 states, 1 input) unless another stream is given.

What a learner promises, and the checks verify:

* shapes: ``predict_one`` gives a new finite ``(n,)`` float array once a rule exists;
* determinism: the same stream gives the same predictions and snapshots, bit for bit, for
  clones and for a pickled-and-restored learner;
* ``clone`` gives an unfitted learner with the same parameters; inputs are never modified;
* invalid input (wrong shape, NaN, inf, non-numeric) raises
  :class:`~efuzzy.errors.ValidationError` naming the argument, and leaves the learner
  bit-for-bit unchanged (its pickle is identical);
* the :class:`~efuzzy.types.RuleBase` snapshot is read-only, is a copy (later learning does
  not change it), is consistent with ``n_rules`` and with ``predict_one`` wherever a rule is
  active, its membership (of whatever family) passes its own invariants and gives
  normalised activations, and a rule whose ``revision`` did not change kept its local model;
* saving is optional: a learner that does not support it refuses ``state_dict`` with a
  :class:`~efuzzy.errors.StateError` naming its class; a learner whose ``state_dict`` does
  not raise hands out numbers, strings and arrays only
  (:mod:`efuzzy.state`), and a fresh learner loading that state, unfitted or mid-stream,
  continues bit for bit; ``load_state`` refuses a fitted learner, and a state with a
  non-finite, negative, missing, truncated or extra entry.

The checks read only the learner-neutral contract of the snapshot (local models, membership
evaluation, active set, nearest rule, revisions), so SS-FBeM's box granules, Gaussian
clusters and one-rule learners are checked alike.
"""

from __future__ import annotations

import functools
import io
import json
import pickle
from collections.abc import Callable
from typing import Any

import numpy as np

from ..errors import EfuzzyError, StateError, ValidationError
from ..learner import Learner
from ..state import from_json, to_json
from ..types import RuleBase

__all__ = ["learner_checks", "henon_stream"]

Check = tuple[str, Callable[[], None]]
Stream = tuple[np.ndarray, np.ndarray]


def henon_stream(steps: int = 150) -> Stream:
    """States ``x(0..steps)`` and inputs ``u(0..steps-1)`` of eq. (hen2) with a small input."""
    u = 0.02 * np.sin(0.9 * np.arange(steps))[:, None]
    x = np.empty((steps + 1, 2))
    x[0] = (1.0, 0.0)
    for k in range(steps):
        x1, x2 = x[k]
        x[k + 1] = (x2 + 1.0 - 1.4 * x1 * x1 + u[k, 0], 0.3 * x1)
    return x, u


def _learn(learner: Learner, stream: Stream, start: int = 0, stop: int | None = None) -> list:
    """Predict-then-learn over ``stream[start:stop]``; the a-priori predictions, in order."""
    x, u = stream
    stop = u.shape[0] if stop is None else stop
    out = []
    for k in range(start, stop):
        y = learner.predict_one(x[k], u[k])
        out.append(None if y is None else np.array(y, copy=True))
        learner.learn_one(x[k], u[k], x[k + 1])
    return out


def _same_predictions(a: list, b: list) -> bool:
    return len(a) == len(b) and all(
        (p is None and q is None)
        or (p is not None and q is not None and np.array_equal(p, q))
        for p, q in zip(a, b, strict=True)
    )


def _same_snapshot(a: RuleBase, b: RuleBase) -> bool:
    return a.equals(b)


def _estimate_mode(learner: Learner, rb: RuleBase) -> str:
    """How the learner combines its rules: ``"blend"`` (eq. outest) or ``"winner"``.

    Read from the learner's ``estimate`` attribute, else the snapshot's, else eq. (outest).
    """
    return getattr(learner, "estimate", None) or getattr(rb, "estimate", None) or "blend"


def _snapshot_estimate(rb: RuleBase, x: np.ndarray, u: np.ndarray, mode: str):
    mu = rb.activations(x)
    if not mu.any():
        return None
    local = rb.a0 + rb.A @ x + rb.B @ u
    return local[int(np.argmax(mu))] if mode == "winner" else mu @ local


def check_unfitted(learner: Learner, stream: Stream) -> None:
    """A fresh learner has no rule, an empty snapshot, and predicts None or an (n,) array."""
    fresh = learner.clone()
    assert fresh.n_rules == 0, f"a fresh learner must have 0 rules, has {fresh.n_rules}"
    rb = fresh.rule_base()
    assert isinstance(rb, RuleBase), f"rule_base must return a RuleBase, got {type(rb)}"
    assert rb.n_rules == 0, f"a fresh learner's snapshot has {rb.n_rules} rules"
    x, u = stream
    y = fresh.predict_one(x[0], u[0])
    assert y is None or np.shape(y) == (x.shape[1],), (
        f"predict_one before learning must return None or shape ({x.shape[1]},), got {y!r}"
    )


def check_shapes(learner: Learner, stream: Stream) -> None:
    """After learning, ``predict_one`` returns a new finite float (n,) array; n_rules >= 1."""
    fitted = learner.clone()
    _learn(fitted, stream)
    x, u = stream
    n = x.shape[1]
    assert isinstance(fitted.n_rules, (int, np.integer)) and fitted.n_rules >= 1, (
        f"n_rules must be a positive int after learning, got {fitted.n_rules!r}"
    )
    xq, uq = x[-1].copy(), u[-1].copy()
    y = fitted.predict_one(xq, uq)
    assert isinstance(y, np.ndarray) and y.shape == (n,) and y.dtype.kind == "f", (
        f"predict_one must return a float array of shape ({n},), got {y!r}"
    )
    assert np.all(np.isfinite(y)), f"predict_one returned a non-finite estimate {y}"
    assert not np.shares_memory(y, xq) and not np.shares_memory(y, uq), (
        "predict_one must return a new array, not a view of its input"
    )
    y[...] = np.nan  # the caller owns the returned array
    assert np.all(np.isfinite(fitted.predict_one(xq, uq))), (
        "writing into a returned estimate changed the learner"
    )


def check_deterministic(learner: Learner, stream: Stream) -> None:
    """Two clones fed the same stream agree bit for bit (predictions and snapshots)."""
    a, b = learner.clone(), learner.clone()
    pa, pb = _learn(a, stream), _learn(b, stream)
    assert _same_predictions(pa, pb), "two clones fed the same stream predicted differently"
    assert _same_snapshot(a.rule_base(), b.rule_base()), (
        "two clones fed the same stream ended with different rule bases"
    )


def check_clone(learner: Learner, stream: Stream) -> None:
    """``clone`` of a trained learner is unfitted, has the same parameters, and relearns alike."""
    trained = learner.clone()
    reference = _learn(trained, stream)
    twin = trained.clone()
    assert type(twin) is type(trained) and twin is not trained, "clone must return a new object"
    assert twin.n_rules == 0, f"clone must be unfitted, has {twin.n_rules} rules"
    pa, pb = trained.get_params(), twin.get_params()
    assert sorted(pa) == sorted(pb), "clone changed the parameter names"
    for key in pa:
        same = (np.array_equal(pa[key], pb[key]) if isinstance(pa[key], np.ndarray)
                else pa[key] == pb[key])
        assert same, f"clone changed parameter {key!r}: {pa[key]!r} -> {pb[key]!r}"
    assert _same_predictions(_learn(twin, stream), reference), (
        "a clone fed the same stream predicts differently from the original"
    )


def check_no_input_mutation(learner: Learner, stream: Stream) -> None:
    """``learn_one`` and ``predict_one`` never write into their arguments."""
    x, u = stream
    fitted = learner.clone()
    for k in range(min(40, u.shape[0])):
        args = [x[k].copy(), u[k].copy(), x[k + 1].copy()]
        for a in args:
            a.setflags(write=False)
        try:
            fitted.predict_one(args[0], args[1])
            fitted.learn_one(*args)
        except ValueError as exc:
            if "read-only" in str(exc):
                raise AssertionError(f"the learner writes into its inputs: {exc}") from exc
            raise
        for a, ref in zip(args, (x[k], u[k], x[k + 1]), strict=True):
            assert np.array_equal(a, ref), "the learner modified an input array"


def _bad_values(x: np.ndarray, fitted: bool) -> list[tuple[str, object]]:
    nan, inf = x.copy(), x.copy()
    nan[0], inf[-1] = np.nan, np.inf
    bad = [("NaN", nan), ("inf", inf), ("a string", "abc"), ("a 2-D array", np.ones((2, 2)))]
    if fitted:
        bad += [("too long", np.append(x, 1.0)), ("too short", x[:-1])]
    return bad


def _assert_rejected(learner: Learner, method: str, args: tuple, arg: str, what: str) -> None:
    """``learner.method(*args)`` raises ValidationError naming ``arg``; the state is kept."""
    before = pickle.dumps(learner)
    try:
        getattr(learner, method)(*args)
    except ValidationError as exc:
        assert isinstance(exc, EfuzzyError) and isinstance(exc, ValueError)
        assert arg in str(exc), (
            f"the error of {method} for {arg} = {what} must name the argument {arg!r}, "
            f"got: {exc}"
        )
    except Exception as exc:  # noqa: BLE001 - any other exception type is a failure
        raise AssertionError(
            f"{method} with {arg} = {what} must raise efuzzy.errors.ValidationError, raised "
            f"{type(exc).__name__}: {exc}"
        ) from exc
    else:
        raise AssertionError(f"{method} accepted {arg} = {what}; it must raise ValidationError")
    assert pickle.dumps(learner) == before, (
        f"{method} rejecting {arg} = {what} changed the learner's state"
    )


def check_invalid_input(learner: Learner, stream: Stream) -> None:
    """Bad input raises ValidationError naming the argument and leaves the state unchanged.

    Tried on a fresh learner (NaN, inf, non-numeric, 2-D; ``x_next`` longer than ``x``) and
    on a trained one (also too long and too short vectors).
    """
    x, u = stream
    half = u.shape[0] // 2
    for fitted in (False, True):
        target = learner.clone()
        if fitted:
            _learn(target, stream, 0, half)
        k = half if fitted else 0
        xk, uk, xn = x[k], u[k], x[k + 1]
        for what, bad in _bad_values(xk, fitted):
            _assert_rejected(target, "learn_one", (bad, uk, xn), "x", what)
            _assert_rejected(target, "learn_one", (xk, uk, bad), "x_next", what)
            _assert_rejected(target, "predict_one", (bad, uk), "x", what)
        for what, bad in _bad_values(uk, fitted):
            if not (what == "too short" and uk.size == 1):
                _assert_rejected(target, "learn_one", (xk, bad, xn), "u", what)
        if not fitted:
            _assert_rejected(target, "learn_one", (xk, uk, np.append(xn, 0.0)), "x_next",
                             "longer than x")
        # the learner still works, exactly as one that never saw the bad input
        reference = learner.clone()
        if fitted:
            _learn(reference, stream, 0, half)
        assert _same_predictions(_learn(target, stream, k), _learn(reference, stream, k)), (
            "a learner that rejected bad input behaves differently afterwards"
        )


def check_snapshot_read_only(learner: Learner, stream: Stream) -> None:
    """Snapshot arrays are read-only copies: later learning does not change a snapshot."""
    x, u = stream
    half = u.shape[0] // 2
    fitted = learner.clone()
    _learn(fitted, stream, 0, half)
    rb = fitted.rule_base()
    arrays = {k: v for k, v in rb.arrays().items() if isinstance(v, np.ndarray)}
    frozen = {k: v.copy() for k, v in arrays.items()}
    for name, arr in arrays.items():
        assert not arr.flags.writeable, f"RuleBase.{name} must be read-only"
    _learn(fitted, stream, half)
    for name, ref in frozen.items():
        assert np.array_equal(rb.arrays()[name], ref), (
            f"RuleBase.{name} of an earlier snapshot changed when the learner kept learning"
        )


def check_snapshot_consistent(learner: Learner, stream: Stream) -> None:
    """Shapes, ``n_rules``, activations and estimates of the snapshot match the learner.

    At every step: ``rule_base().n_rules == n_rules``, and the membership describes as many
    rules and passes its own invariants (``membership.validate()``); normalised activations
    are non-negative and sum to 1 when a rule is active, ``active`` lists the rules with a
    positive activation and ``nearest`` is a rule index; where a rule is active
    ``predict_one`` equals the snapshot's estimate (eq. (outest), or the most activated
    rule's local model for a learner with ``estimate="winner"``); revisions never decrease
    and a rule whose revision did not change kept its local model; ``n_active`` counts the
    rules the snapshot finds active, before and after a prediction.
    """
    x, u = stream
    n, m = x.shape[1], u.shape[1]
    fitted = learner.clone()
    previous = fitted.rule_base()
    compared = 0
    for k in range(u.shape[0]):
        fitted.learn_one(x[k], u[k], x[k + 1])
        rb = fitted.rule_base()
        c = fitted.n_rules
        assert rb.n_rules == c, f"snapshot has {rb.n_rules} rules, n_rules says {c} (k={k})"
        shapes = {"a0": (c, n), "A": (c, n, n), "B": (c, n, m), "revision": (c,)}
        for name, shape in shapes.items():
            got = getattr(rb, name).shape
            assert got == shape, f"RuleBase.{name} has shape {got}, expected {shape} (k={k})"
        assert rb.membership.n_rules == c, (
            f"the {rb.membership.family!r} membership describes {rb.membership.n_rules} "
            f"rules, the snapshot has {c} (k={k})")
        try:
            rb.membership.validate()
        except ValidationError as exc:
            raise AssertionError(f"the snapshot's membership is invalid (k={k}): {exc}") from exc
        c0 = previous.n_rules
        assert np.all(rb.revision[:c0] >= previous.revision), (
            f"a rule's revision decreased (k={k})"
        )
        same = rb.revision[:c0] == previous.revision
        for name in ("a0", "A", "B") if c0 else ():
            now, before = getattr(rb, name)[:c0], getattr(previous, name)
            changed = ~np.all((now == before).reshape(c0, -1), axis=1) & same
            assert not changed.any(), (
                f"rule(s) {np.flatnonzero(changed).tolist()} changed {name} without a new "
                f"revision (k={k})"
            )
        mode = _estimate_mode(fitted, rb)
        xq, uq = x[k + 1], u[min(k + 1, u.shape[0] - 1)]
        mu = rb.activations(xq)
        active = int(np.count_nonzero(mu > 0.0))
        assert fitted.n_active(xq) == active, (
            f"n_active = {fitted.n_active(xq)} but the snapshot has {active} active rules (k={k})"
        )
        assert np.all(mu >= 0.0), f"negative normalised activation (k={k})"
        assert np.array_equal(rb.active(xq), np.flatnonzero(mu > 0.0)), (
            f"active() = {rb.active(xq)} is not the rules with mu^ir > 0 (k={k})")
        if c:
            near = rb.nearest(xq)
            assert isinstance(near, int) and 0 <= near < c, (
                f"nearest() = {near!r} is not a rule index in [0, {c}) (k={k})")
        if mu.any():
            assert abs(mu.sum() - 1.0) <= 1e-12, (
                f"normalised activations sum to {mu.sum()!r}, not 1 (k={k}), eq. (boundc)"
            )
            expected = _snapshot_estimate(rb, xq, uq, mode)
            got = fitted.predict_one(xq, uq)
            assert fitted.n_active(xq) == active, (
                f"n_active after predict_one = {fitted.n_active(xq)}, snapshot {active} (k={k})"
            )
            assert got is not None and np.allclose(got, expected, rtol=1e-9, atol=1e-12), (
                f"predict_one = {got} but the snapshot ({mode}) gives {expected} (k={k})"
            )
            compared += 1
        previous = rb
    assert compared > 0, "no state of the stream activated a rule; the check compared nothing"


def check_pickle(learner: Learner, stream: Stream) -> None:
    """A learner pickled mid-stream and restored continues bit for bit."""
    x, u = stream
    half = u.shape[0] // 2
    original = learner.clone()
    _learn(original, stream, 0, half)
    try:
        restored = pickle.loads(pickle.dumps(original))
    except Exception as exc:  # noqa: BLE001 - report any pickling failure as a check failure
        raise AssertionError(f"learner cannot be pickled: {type(exc).__name__}: {exc}") from exc
    assert _same_snapshot(restored.rule_base(), original.rule_base()), (
        "the unpickled learner has a different rule base"
    )
    assert _same_predictions(_learn(restored, stream, half), _learn(original, stream, half)), (
        "the unpickled learner continues differently from the original"
    )
    assert _same_snapshot(restored.rule_base(), original.rule_base()), (
        "the unpickled learner ends with a different rule base"
    )


def _through_files(state: dict[str, Any]) -> dict[str, Any]:
    """``state`` written as JSON and ``.npy`` (no pickle) and read back."""
    out: dict[str, Any] = {}
    for key, value in state.items():
        if isinstance(value, np.ndarray):
            buf = io.BytesIO()
            np.save(buf, value, allow_pickle=False)
            buf.seek(0)
            out[key] = np.load(buf, allow_pickle=False)
        else:
            out[key] = from_json(json.loads(json.dumps(to_json(value, key), allow_nan=False)))
    return out


def _refused(learner: Learner, state: dict[str, Any], what: str) -> None:
    fresh = learner.clone()
    try:
        fresh.load_state(state)
    except StateError:
        assert _same_snapshot(fresh.rule_base(), learner.clone().rule_base()), (
            f"a refused load_state (a state with {what}) changed the learner")
        return
    except Exception as exc:  # noqa: BLE001 - any other error type breaks the contract
        raise AssertionError(f"load_state raised {type(exc).__name__} (not StateError) for "
                             f"a state with {what}: {exc}") from exc
    raise AssertionError(f"load_state accepted a state with {what}")


def check_state(learner: Learner, stream: Stream) -> None:
    """A learner that supports saving resumes bit for bit from its state, through JSON and
    ``.npy``, and refuses bad states (module docstring)."""
    x, u = stream
    half = u.shape[0] // 2
    original = learner.clone()
    try:
        empty = original.state_dict()
    except StateError as exc:  # saving is optional, but a refusal says whose it is
        assert type(learner).__name__ in str(exc), (
            f"state_dict's refusal does not name the learner: {exc}")
        return
    for start, state in ((0, empty), (half, None)):
        if state is None:
            _learn(original, stream, 0, half)
            state = original.state_dict()
        restored = learner.clone()
        restored.load_state(_through_files(state))
        assert _same_snapshot(restored.rule_base(), original.rule_base()), (
            f"the learner loaded from its state after {start} samples has another rule base")
        twin = pickle.loads(pickle.dumps(original))
        assert _same_predictions(_learn(restored, stream, start), _learn(twin, stream, start)), (
            f"the learner loaded from its state after {start} samples continues differently")
        assert _same_snapshot(restored.rule_base(), twin.rule_base()), (
            f"the learner loaded from its state after {start} samples ends differently")
    try:
        original.load_state(state)
    except StateError:
        pass
    else:
        raise AssertionError("load_state accepted a learner that has learnt already")
    _refused(learner, {**state, "unexpected": 1}, "an extra entry 'unexpected'")
    for key, value in state.items():
        _refused(learner, {k: v for k, v in state.items() if k != key}, f"no entry {key!r}")
        if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
            _refused(learner, {**state, key: -1}, f"{key} = -1")
        if not isinstance(value, np.ndarray) or value.size == 0:
            continue
        bad = value.copy()
        bad.flat[-1] = np.nan if bad.dtype.kind == "f" else -1
        _refused(learner, {**state, key: bad}, f"{'NaN' if bad.dtype.kind == 'f' else '-1'} in "
                 f"{key!r}")
        _refused(learner, {**state, key: value[:-1]}, f"{key!r} one row short")


def check_repr(learner: Learner, stream: Stream) -> None:
    """``repr`` works and names the class."""
    text = repr(learner)
    assert type(learner).__name__ in text, f"repr does not name the class: {text!r}"


_CHECKS = (
    check_unfitted, check_shapes, check_deterministic, check_clone, check_no_input_mutation,
    check_invalid_input, check_snapshot_read_only, check_snapshot_consistent, check_pickle,
    check_state, check_repr,
)


def learner_checks(learner: Learner, stream: Stream | None = None) -> list[Check]:
    """Every conformance check for ``learner``, as ``(name, zero-argument callable)`` pairs.

    Parameters
    ----------
    learner : the learner to check (never modified: every check works on clones).
    stream : ``(states (K+1, n), inputs (K, m))`` to learn from; default
        :func:`henon_stream`.
    """
    if not isinstance(learner, Learner):
        raise TypeError(f"learner_checks needs a Learner instance, got {type(learner).__name__}")
    stream = henon_stream() if stream is None else stream
    return [(check.__name__, functools.partial(check, learner, stream)) for check in _CHECKS]
