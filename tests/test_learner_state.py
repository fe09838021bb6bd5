"""The learner state API: every built-in learner saves and resumes bit for bit, a learner
without it says so, and the conformance check of saving bites."""

from __future__ import annotations

import numpy as np
import pytest

import efuzzy
from efuzzy import registry
from efuzzy.change import ChangeEvent
from efuzzy.errors import StateError
from efuzzy.learner import Learner
from efuzzy.learners import ETS, SSFBeM
from efuzzy.state import from_json, read_state, to_json, write_state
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


class RefusesAnonymously(SSFBeM):
    def state_dict(self):
        raise StateError("cannot save")


@pytest.mark.parametrize("cls, match", [
    (RefusesAnonymously, "refusal does not name the learner"),
    (AcceptsNaN, "accepted a state with NaN"),
    (SavesACallable, "cannot be saved"),
    (ForgetsTheCovariances, "continues differently"),
])
def test_the_saving_check_fails_on_learners_that_break_the_contract(cls, match):
    with pytest.raises((AssertionError, StateError), match=match):
        check_state(cls(rho=0.3), henon_stream(150))


# ------------------------------------------------- change detection and the adaptive B
JUMP = {"constant": [[1500, 1.0], [1500, 0.85]]}


def _forced(learner, start, stop, x):
    """Learn the Henon map whose constant jumps at k = 1500, forced by a small input (the
    adaptive input model learns ``B^i`` only from data where ``u != 0``); the predictions
    and detections of each step, and the state reached."""
    plant, out = efuzzy.make("plant", "henon-tv", **JUMP), []
    for k in range(start, stop):
        u = np.array([0.01 * np.sin(0.7 * k)])
        x_next = plant.step(k, x, u)
        estimate = learner.predict_one(x, u)
        out.append((None if estimate is None else estimate.tobytes(), learner.changes))
        learner.learn_one(x, u, x_next)
        x = x_next
    return out, x


def _through_disk(state, path):
    """``state`` written as a saved state (JSON + npz) and read back."""
    values = {k: to_json(v, k) for k, v in state.items() if not isinstance(v, np.ndarray)}
    arrays = {k: v for k, v in state.items() if isinstance(v, np.ndarray)}
    body, read = read_state(write_state(path, {"learner": values}, arrays))
    return {**{k: from_json(v) for k, v in body["learner"].items()}, **read}


def _held(P, m=1):
    """Rules whose covariance holds the input block exactly (zero rows and columns)."""
    return ~(P[:, -m:].any(axis=(1, 2)) | P[:, :, -m:].any(axis=(1, 2)))


@pytest.mark.parametrize("save_at", [1499, 1510, 1560], ids=lambda k: f"after k={k}")
def test_the_detector_and_the_adaptive_input_model_resume_bit_for_bit(save_at, tmp_path):
    """Saved before the jump (reference levels), amid CUSUM statistics that are rising
    (``g > 0``, detections to come), and once detections have made B^i a parameter of some
    rules while the others still hold the known B."""
    whole = SSFBeM(rho=0.3, rls_update="active")
    _, x = _forced(whole, 0, save_at + 1, np.array([1.0, 0.0]))
    state = whole.state_dict()
    assert state["detector_count"].max() >= 30  # tested rules, with reference levels
    if save_at == 1510:
        assert np.any(state["detector_statistic"] > 0.0) and state["changes"] == []
    if save_at > 1500:
        assert state["input_learned"] and whole.n_changes > 0
        assert 0 < _held(state["P"]).sum() < state["rules"]  # held and re-opened rules
    restored = SSFBeM(rho=0.3, rls_update="active")
    restored.load_state(_through_disk(state, tmp_path / "s"))
    assert restored.changes == whole.changes and restored.n_changes == whole.n_changes
    expected, _ = _forced(whole, save_at + 1, 1700, x)
    resumed, _ = _forced(restored, save_at + 1, 1700, x)
    assert resumed == expected
    assert any(changes for _, changes in expected)  # the continuation detects changes
    assert restored.rule_base().equals(whole.rule_base())
    np.testing.assert_array_equal(restored.covariances(), whole.covariances())


def test_a_detector_state_that_is_lost_changes_what_is_detected():
    """The statistics matter: zeroing them (what a save without them would load) detects
    differently, so the bit-for-bit resume above could fail."""
    whole = SSFBeM(rho=0.3, rls_update="active")
    _, x = _forced(whole, 0, 1511, np.array([1.0, 0.0]))
    state = whole.state_dict()
    forgetful = SSFBeM(rho=0.3, rls_update="active")
    forgetful.load_state({**state, "detector_statistic": np.zeros(state["rules"])})
    expected, _ = _forced(whole, 1511, 1560, x)
    forgot, _ = _forced(forgetful, 1511, 1560, x)
    assert [c for _, c in forgot] != [c for _, c in expected]


def _couple(P):
    """Input rows and columns that are not zero, with a zero input variance."""
    P[3, 1] = P[1, 3] = 1e-3


def _adaptive_state():
    learner = SSFBeM(rho=0.3, rls_update="active")
    _forced(learner, 0, 1561, np.array([1.0, 0.0]))
    return learner.state_dict()


@pytest.mark.parametrize("change, match", [
    (lambda s: s.update(input_learned=1), "input_learned.*true or false"),
    (lambda s: s["theta"].__setitem__((int(np.flatnonzero(_held(s["P"]))[0]), 3, 0), 0.9),
     "input matrix other than the known B"),
    (lambda s: _couple(s["P"][int(np.flatnonzero(_held(s["P"]))[0])]),
     "positive definite matrices; matrix"),
    (lambda s: s.update(input_learned=False), "entry 'theta' must have shape"),
    (lambda s: s["detector_sumsq"].__setitem__(0, -1.0), "detector_sumsq.*>= 0"),
    (lambda s: s["detector_statistic"].__setitem__(0, np.inf), "detector_statistic.*finite"),
    (lambda s: s.update(detector_count=np.zeros(s["rules"], np.int64)),
     "detector_sumsq.*must be 0 for a rule whose detector_count is 0"),
    (lambda s: s.update(changes=[[s["rules"], 5.0]]), "changes.*0 <= rule < "),
    (lambda s: s.update(changes=[[0, float("nan")]]), "changes.*statistic >= 0"),
    (lambda s: s.pop("detector_count"), "entry 'detector_count' is missing"),
    (lambda s: s.update(n_changes=0, changes=[[0, 5.0]]), "changes.*more than n_changes = 0"),
], ids=["input_learned not bool", "held rule with another B", "held block coupled",
        "input block without input_learned", "negative sum of squares", "inf statistic",
        "sum without count", "change of a rule that does not exist", "NaN statistic",
        "no detector_count", "more detections than counted"])
def test_a_bad_detector_or_adaptive_state_is_refused_naming_the_entry(change, match):
    state = _adaptive_state()
    change(state)
    fresh = SSFBeM(rho=0.3, rls_update="active")
    with pytest.raises(StateError, match=match):
        fresh.load_state(state)
    assert fresh.n_rules == 0 and fresh.n_samples == 0


def test_the_detector_entries_belong_to_the_learners_settings():
    state = _adaptive_state()
    with pytest.raises(StateError, match="n_changes' is 7, but change_detection='off'"):
        SSFBeM(rho=0.3, rls_update="active", change_detection="off").load_state(state)
    with pytest.raises(StateError, match=r"unexpected entries \['changes', 'detector_count'"):
        SSFBeM(rho=0.3, change_detection="off").load_state(_learnt(SSFBeM(rho=0.3)).state_dict())
    with pytest.raises(StateError, match="'P' must hold positive definite matrices"):
        SSFBeM(rho=0.3, rls_update="active", input_model="learned").load_state(state)
    with pytest.raises(StateError, match=r"unexpected entries \['input_learned'\]"):
        SSFBeM(rho=0.3, input_model="known").load_state(_learnt(SSFBeM(rho=0.3)).state_dict())
    quiet = _learnt(SSFBeM(rho=0.3, change_detection="off")).state_dict()
    assert not any(key.startswith("detector") for key in quiet) and quiet["n_changes"] == 0


@pytest.mark.parametrize("kind", ["page-hinkley", "adwin", "kswin"])
def test_a_river_detector_refuses_to_save_and_to_load_saying_why(kind):
    pytest.importorskip("river")
    learner = _learnt(SSFBeM(rho=0.3, change_detection=kind), 40)
    with pytest.raises(StateError, match=f"change_detection='{kind}' cannot save.*River "
                                         "objects.*use change_detection='cusum' or 'off'"):
        learner.state_dict()
    state = _learnt(SSFBeM(rho=0.3), 40).state_dict()
    with pytest.raises(StateError, match="River objects"):
        SSFBeM(rho=0.3, change_detection=kind).load_state(state)
    check_state(SSFBeM(rho=0.3, change_detection=kind), henon_stream(60))  # optional


def test_an_infinite_detection_statistic_is_saved_and_loaded(tmp_path):
    """A residual at a rule whose reference level is 0 has z = inf, and fires with g = inf."""
    state = {**_adaptive_state(), "changes": [[2, float("inf")]]}
    restored = SSFBeM(rho=0.3, rls_update="active")
    restored.load_state(_through_disk(state, tmp_path / "s"))
    assert restored.changes == (ChangeEvent(1560, 2, float("inf")),)
