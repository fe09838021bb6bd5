"""The learner state API: every built-in learner saves and resumes bit for bit, a learner
without it says so, and the conformance check of saving bites."""

from __future__ import annotations

import numpy as np
import pytest

from efuzzy import registry
from efuzzy.errors import StateError
from efuzzy.learner import Learner
from efuzzy.learners import ETS, SSFBeM
from efuzzy.testing.checks_learner import check_state, henon_stream
from efuzzy.types import RuleBase


class Memoryless(Learner):
    """A learner that implements nothing of the state API."""

    def learn_one(self, x, u, x_next):
        pass

    def predict_one(self, x, u):
        return None

    def rule_base(self) -> RuleBase:
        raise NotImplementedError

    @property
    def n_rules(self) -> int:
        return 0


def _learnt(learner, steps=120):
    x, u = henon_stream(steps)
    for k in range(steps):
        learner.learn_one(x[k], u[k], x[k + 1])
    return learner


def test_a_learner_without_the_state_api_refuses_to_save_and_to_load_naming_itself():
    with pytest.raises(StateError, match="Memoryless does not support saving"):
        Memoryless().state_dict()
    with pytest.raises(StateError, match="Memoryless does not support loading"):
        Memoryless.from_state({})
    check_state(Memoryless(), henon_stream(20))  # optional: the check passes


@pytest.mark.parametrize("name", ["ss-fbem", "rls-affine", "ets", "sindy", "oracle"])
def test_every_built_in_learner_supports_saving(name):
    cls = registry.get("learner", name)
    learner = cls(**next(iter(cls._unit_test_params())))
    state = _learnt(learner, 90).state_dict()
    assert isinstance(state, dict) and state
    assert all(v.dtype in (np.float64, np.int64, np.bool_) for v in state.values()
               if isinstance(v, np.ndarray))


def test_the_ssfbem_state_holds_the_rule_base_and_the_covariances():
    learner = _learnt(SSFBeM(rho=0.3, rls_update="active"))
    state = learner.state_dict()
    rb = learner.rule_base()
    assert state["rules"] == rb.n_rules == state["n_created"]
    np.testing.assert_array_equal(state["lower"], rb.membership.lower)
    np.testing.assert_array_equal(state["revision"], rb.revision)
    np.testing.assert_array_equal(state["P"], learner.covariances())
    state["P"][0, 0, 0] = -1.0  # the state is a copy
    assert learner.covariances()[0, 0, 0] > 0


@pytest.mark.parametrize("change, match", [
    (lambda s: s.update(P=s["P"] * np.where(np.eye(s["P"].shape[1]), -1.0, 1.0)),
     "positive definite"),
    (lambda s: s["P"].__setitem__((0, 0, 1), s["P"][0, 0, 1] + 1.0), "symmetric"),
    (lambda s: s["upper"].__setitem__((0, 0), s["lower"][0, 0] + 0.31), "wider than rho"),
    (lambda s: s["lower"].__setitem__((0, 0), s["upper"][0, 0] + 0.01), "upper.*>= lower"),
    (lambda s: s.update(rules=s["rules"] + 1), "rules.*must be >= 0, <= "),
    (lambda s: s.update(n_created=s["n_samples"] + 1), "n_created"),
    (lambda s: s.update(n=3), "entry 'lower' must have shape"),
    (lambda s: s.update(theta=s["theta"].astype(np.float32)), "float64"),
    (lambda s: s.update(revision=s["revision"].astype(float)), "int64"),
    (lambda s: s.update(trace0=-s["trace0"]), "trace0.*positive"),
], ids=["indefinite P", "asymmetric P", "wide granule", "lower above upper", "rules",
        "n_created", "dimension", "float32", "float revision", "trace0"])
def test_a_bad_ssfbem_state_is_refused_naming_the_entry(change, match):
    state = _learnt(SSFBeM(rho=0.3)).state_dict()
    change(state)
    fresh = SSFBeM(rho=0.3)
    with pytest.raises(StateError, match=match):
        fresh.load_state(state)
    assert fresh.n_rules == 0 and fresh.n_samples == 0


def test_a_state_is_refused_by_a_learner_whose_parameters_do_not_fit_it():
    state = _learnt(SSFBeM(rho=0.3)).state_dict()
    with pytest.raises(StateError, match="n.*is 2, but the parameters fix 3"):
        SSFBeM(rho=0.3, input_matrix=np.eye(3)[:, :1]).load_state(state)
    with pytest.raises(StateError, match="wider than rho = 0.05"):
        SSFBeM(rho=0.05).load_state(state)
    with pytest.raises(StateError, match="ETS state: entry 'n_replaced' is missing"):
        ETS().load_state(state)


class AcceptsNaN(SSFBeM):
    def load_state(self, state):
        super().load_state({k: np.nan_to_num(v) if isinstance(v, np.ndarray) else v
                            for k, v in state.items()})


class SavesACallable(SSFBeM):
    def state_dict(self):
        return {**super().state_dict(), "hook": print}


class ForgetsTheCovariances(SSFBeM):
    def load_state(self, state):
        super().load_state(state)
        if self._c:
            self._P[: self._c] = 100.0 * np.eye(self._P.shape[1])


@pytest.mark.parametrize("cls, match", [
    (AcceptsNaN, "accepted a state with NaN"),
    (SavesACallable, "cannot be saved"),
    (ForgetsTheCovariances, "continues differently"),
])
def test_the_saving_check_fails_on_learners_that_break_the_contract(cls, match):
    with pytest.raises((AssertionError, StateError), match=match):
        check_state(cls(rho=0.3), henon_stream(150))
