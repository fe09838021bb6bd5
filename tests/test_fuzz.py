"""Hypothesis fuzzing of the public entry points with random and malformed input.

Targets: the study loader (TOML text and parsed mappings), ``efuzzy.make``,
``efuzzy.simulate``, a learner's ``learn_one`` / ``predict_one`` and the designers' ``design``
with random rule bases. The property everywhere: nothing escapes but the documented error
types (:mod:`efuzzy.errors`), each with a message; a learner that rejects a sample is left
unchanged; a designer never raises and certifies only Schur-stable gains.

:data:`COUNTS` tallies every example by target and outcome (``accepted`` / ``rejected``);
``benchmarks/reliability_table.py`` reports it. Examples are derandomised so CI is repeatable.
"""

from __future__ import annotations

import math
import pickle
import warnings
from collections import Counter

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import efuzzy
from efuzzy.errors import EfuzzyError
from efuzzy.learners.ssfbem import SSFBeM
from efuzzy.registry import GROUPS, get, names
from efuzzy.study.spec import Study
from efuzzy.testing import strategies as efs
from efuzzy.types import RuleBase

pytestmark = pytest.mark.fuzz

COUNTS: Counter[tuple[str, str]] = Counter()


def fuzz_settings(n: int):
    return settings(max_examples=n, deadline=None, derandomize=True, database=None,
                    suppress_health_check=list(HealthCheck))


def documented(target: str, call) -> object:
    """Run ``call``: it may only succeed or raise a documented error with a message."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # overflow in a rejected sample
            out = call()
    except EfuzzyError as exc:
        assert str(exc).strip(), f"{target}: {type(exc).__name__} without a message"
        COUNTS[target, "rejected"] += 1
        return exc
    COUNTS[target, "accepted"] += 1
    return out


# ------------------------------------------------------------------------ atoms
FLOATS = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(
    [0.0, -0.0, 1e-300, 1e300, -1e300, 0.3, 1.0, 1.5, 600.0])
INTS = st.integers(-10, 10) | st.sampled_from([0, 1, 2, 500, 600, 10**12, -(10**12)])
# no ":" -- a study's experiment may be "module:function", which the loader imports
TEXT = st.text(st.characters(blacklist_characters=":"), max_size=12) | st.sampled_from(
    ["henon", "ss-fbem", "lqr", "fuzzy-lyapunov", "scs", "raise", "skip", "relax", "", "nan"])
SCALARS = st.none() | st.booleans() | INTS | FLOATS | TEXT
VALUES = st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=4)
                      | st.dictionaries(TEXT, inner, max_size=3), max_leaves=8)

# ------------------------------------------------------------------- study files
VALID_STUDIES = [
    {"experiment": "prediction", "params": {"steps": 20},
     "plant": {"name": "henon"}, "learner": {"name": "ss-fbem", "params": {"rho": 0.3}},
     "grid": {"learner.rho": [0.2, 0.4]}, "seeds": [0, 1]},
    {"experiment": "closed-loop", "params": {"steps": 30, "control": [20, 30]},
     "plant": {"name": "henon"}, "learner": {"name": "ss-fbem"},
     "designer": {"name": "lqr"}, "grid": [{"params.fallback": ["keep", "relax"]}],
     "skip": [{"params.fallback": "keep", "reason": "why not"}],
     "report": {"pivot": [{"index": "fallback", "values": "energy"}]}},
    {"experiment": "prediction", "plant": {"name": "lozi", "params": {"a": 1.7}},
     "learner": {"name": "ss-fbem"}, "repetitions": 2,
     "grid": {"zip": [{"learner.rho": [0.2, 0.3], "params.steps": [10, 20]}]},
     "published": {"on": ["rho"], "columns": ["rho", "rules"], "rows": [[0.2, 5]]}},
]
ADDRESSES = ["learner.rho", "params.steps", "plant.name", "designer.name", "params.control",
             "plant.alpha", "learner.forgetting", "params.history", "params.on_invalid",
             "designer.zeta", "solver.name", "bogus", "params.", ".rho"]
KEYS = ["experiment", "name", "params", "grid", "skip", "seeds", "repetitions", "published",
        "report", "figures", "plant", "learner", "designer", "solver", "rho", "steps",
        "control", "zip", "pivot", "index", "values", "gird"]


def _paths(obj, prefix=()):
    """Every (path, value) of a nested mapping/list."""
    yield prefix, obj
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _paths(v, (*prefix, i))


def mutate(draw, data):
    """Replace, delete or add one entry somewhere in ``data`` (a deep copy)."""
    paths = [p for p, _ in _paths(data) if p]
    path = draw(st.sampled_from(paths))
    parent = data
    for key in path[:-1]:
        parent = parent[key]
    action = draw(st.integers(0, 2))
    if action == 0:
        parent[path[-1]] = draw(VALUES)
    elif action == 1:
        del parent[path[-1]]
    elif isinstance(parent, dict):
        parent[draw(st.sampled_from(KEYS + ADDRESSES) | TEXT)] = draw(VALUES)
    else:
        parent.append(draw(VALUES))


@st.composite
def study_dicts(draw):
    """A valid study with 0-3 random mutations (a third of them stay valid)."""
    data = pickle.loads(pickle.dumps(draw(st.sampled_from(VALID_STUDIES))))
    for _ in range(draw(st.sampled_from([0, 0, 1, 1, 2, 3]))):
        mutate(draw, data)
    return data


def _toml(obj) -> str:
    """A small TOML writer for the study dicts (inline tables for nested mappings)."""
    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, float) and not math.isfinite(v):
            return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{" + ", ".join(f"{value(str(k))} = {value(x)}" for k, x in v.items()) + "}"
        return "nan" if v is None else repr(v)

    return "\n".join(f"{value(str(k))} = {value(v)}" for k, v in obj.items())


@st.composite
def toml_texts(draw) -> str:
    """The TOML of a (mutated) study, then 0-2 line-level edits: junk, deletion, truncation."""
    lines = _toml(draw(study_dicts())).split("\n")
    for _ in range(draw(st.sampled_from([0, 0, 1, 2]))):
        i = draw(st.integers(0, len(lines) - 1)) if lines else 0
        action = draw(st.integers(0, 3))
        if action == 0:
            lines.insert(i, draw(st.text(st.characters(blacklist_characters=":"),
                                         max_size=20)))
        elif action == 1 and lines:
            del lines[i]
        elif action == 2 and lines:
            lines[i] = lines[i][: draw(st.integers(0, len(lines[i])))]
        else:
            lines.insert(i, draw(st.sampled_from(["[[grid]]", "[plant]", "[gird]",
                                                  "[params]", "[[skip]]"])))
    return "\n".join(lines)


@fuzz_settings(400)
@given(toml_texts())
def test_fuzz_study_text(text):
    out = documented("study text", lambda: Study.from_text(text, "fuzz.toml"))
    if isinstance(out, Study):
        assert out.runs()


@fuzz_settings(400)
@given(study_dicts())
def test_fuzz_study_dict(data):
    out = documented("study dict", lambda: Study.from_dict(data, "fuzz"))
    if isinstance(out, Study):
        assert out.runs() and len({r.key for r in out.runs()}) == len(out.runs())


# ------------------------------------------------------------------------ make
def _valid_params(group: str, name: str) -> list[dict]:
    return [dict(p) for p in get(group, name)._unit_test_params()]


@st.composite
def make_calls(draw):
    """A valid plug-in configuration with 0-2 corrupted (or unknown) parameters, or a bad
    group or name."""
    group = draw(st.sampled_from(list(GROUPS)))
    name = draw(st.sampled_from(names(group)))
    params = draw(st.sampled_from(_valid_params(group, name)))
    valid = get(group, name)._param_names()
    for _ in range(draw(st.sampled_from([0, 1, 1, 2]))):
        params[draw(st.sampled_from([*valid, "bogus"]))] = draw(VALUES)
    which = draw(st.integers(0, 7))
    if which == 0:
        group = draw(SCALARS)
    elif which == 1:
        name = draw(SCALARS)
    return group, name, params


@fuzz_settings(300)
@given(make_calls())
def test_fuzz_make(call):
    group, name, params = call
    documented("make", lambda: efuzzy.make(group, name, **params))


# -------------------------------------------------------------------- simulate
@st.composite
def simulate_calls(draw):
    """A valid short run, then 0-2 arguments replaced by random values."""
    steps = draw(st.integers(5, 40))
    k_on = draw(st.integers(0, steps))
    args = {
        "plant": draw(st.sampled_from(["henon", "lozi", "henon-3d"])),
        "learner": draw(st.sampled_from(["ss-fbem", SSFBeM(rho=0.4)])),
        "designer": draw(st.sampled_from([None, "lqr", "fuzzy-lyapunov", "common-p"])),
        "steps": steps, "control": (k_on, draw(st.integers(k_on, steps))),
        "fallback": draw(st.sampled_from(["keep", "withhold", "relax"])),
        "measurement_noise": draw(st.sampled_from([0.0, 1e-3])),
        "seed": draw(st.integers(0, 3)), "on_invalid": draw(st.sampled_from(["raise", "skip"])),
    }
    if draw(st.integers(0, 5)) == 0:  # a start the plant diverges from, at once or later
        args["x0"] = draw(st.sampled_from([[1e300, 1e300, 0.0], [1e200, 0.0, 0.0],
                                           [5.0, 5.0, 5.0]]))[: 3 if args["plant"] ==
                                                               "henon-3d" else 2]
    optional = {"x0": st.lists(FLOATS, max_size=3), "setpoint": st.lists(FLOATS, max_size=3),
                "bands": st.lists(FLOATS, max_size=3), "process_noise": FLOATS}
    for _ in range(draw(st.sampled_from([0, 0, 1, 2]))):
        key = draw(st.sampled_from([*args, *optional]))
        args[key] = draw(optional.get(key, VALUES) | VALUES)
    return args


@fuzz_settings(200)
@given(simulate_calls())
def test_fuzz_simulate(args):
    args = dict(args)
    if isinstance(args["learner"], SSFBeM):
        args["learner"] = args["learner"].clone()  # a fresh learner per example
    plant, learner, designer = args.pop("plant"), args.pop("learner"), args.pop("designer")
    out = documented("simulate", lambda: efuzzy.simulate(plant, learner, designer, **args))
    if not isinstance(out, EfuzzyError):
        assert len(out.trajectory) <= args["steps"]


# --------------------------------------------------------------------- learner
SAMPLES = (arrays(np.float64, st.integers(0, 3), elements=FLOATS) | st.lists(FLOATS, max_size=3)
           | VALUES)
GOOD_X = arrays(np.float64, (2,), elements=st.floats(-1.5, 1.5))
GOOD_U = arrays(np.float64, (1,), elements=st.floats(-1, 1))


@st.composite
def samples(draw):
    """A plausible transition, with 0-2 of its three vectors replaced by random input."""
    x, u, x_next = draw(GOOD_X), draw(GOOD_U), draw(GOOD_X)
    parts = [x, u, x_next]
    for _ in range(draw(st.sampled_from([0, 0, 1, 2]))):
        parts[draw(st.integers(0, 2))] = draw(SAMPLES)
    return parts


def _trained() -> SSFBeM:
    learner = SSFBeM(rho=0.3)
    x = np.array([0.1, 0.0])
    for _ in range(30):
        x_next = np.array([x[1] + 1.0 - 1.4 * x[0] ** 2, 0.3 * x[0]])
        learner.learn_one(x, np.zeros(1), x_next)
        x = x_next
    return learner


TRAINED = pickle.dumps(_trained())


@fuzz_settings(400)
@given(samples(), st.booleans())
def test_fuzz_learner_samples(sample, predict):
    x, u, x_next = sample
    learner = pickle.loads(TRAINED)
    out = documented("learner", (lambda: learner.predict_one(x, u)) if predict
                     else (lambda: learner.learn_one(x, u, x_next)))
    if isinstance(out, EfuzzyError) or predict:
        assert pickle.dumps(learner) == TRAINED, "a rejected or read-only call changed state"
    else:
        assert np.isfinite(learner.covariances()).all(), "an accepted sample broke RLS"
        rb = learner.rule_base()
        g = rb.membership
        assert np.all(g.upper - g.lower <= learner.rho)


# ------------------------------------------------------------------- designers
@st.composite
def design_calls(draw):
    rb = draw(efs.rule_bases(n_states=2, n_inputs=1, n_rules=(1, 3), stabilisable=None))
    x = draw(efs.states(2, 0.5))
    rules = np.arange(rb.n_rules)
    corrupt = draw(st.integers(0, 5))
    if corrupt == 1:  # a non-finite or huge model entry
        A = np.array(rb.A)
        A[draw(st.integers(0, rb.n_rules - 1)), 0, 0] = draw(st.sampled_from(
            [math.nan, math.inf, 1e12]))
        rb = RuleBase(rb.a0, A, rb.B, rb.revision, rb.membership)
    elif corrupt == 2:
        x = draw(SAMPLES)
    elif corrupt == 3:
        rules = draw(st.sampled_from([np.array([], int), np.array([7]), np.array([0, 0]),
                                      np.array([0.5]), "0"]))
    return draw(st.sampled_from(["fuzzy-lyapunov", "common-p", "feng-relaxed", "lqr"])), rb, \
        x, rules


@fuzz_settings(200)
@given(design_calls())
def test_fuzz_designers(call):
    name, rb, x, rules = call
    d = efuzzy.make("designer", name).design(rb, x, rules)  # must never raise
    COUNTS["designer", "accepted" if d.certified else "rejected"] += 1
    if not d.certified:
        assert d.K is None and d.u0 is None and d.message.strip()
        return
    idx = np.asarray(d.rules)
    radius = np.abs(np.linalg.eigvals(rb.A[idx] + rb.B[idx] @ d.K)).max()
    assert radius < 1.0 and np.isfinite(d.u0).all()


def test_fuzzing_ran_at_least_1000_cases():
    """Runs last in this module: the per-target budgets add up to at least 1,000 cases."""
    budgets = [400, 400, 300, 200, 400, 200]
    assert sum(budgets) >= 1000
    if COUNTS:  # the fuzz tests above ran in this session
        assert sum(COUNTS.values()) >= 1000, dict(COUNTS)
