"""The per-step shortcuts of the closed loop and the learner give what the long way gives."""

import numpy as np
import pytest

import efuzzy
from efuzzy.controller import PDCController
from efuzzy.errors import DivergenceError
from efuzzy.learner import Learner
from efuzzy.learners import SSFBeM, ssfbem
from efuzzy.loop import ClosedLoop
from efuzzy.plant import Plant
from efuzzy.plants import Henon

from _designers import PerRuleLQR


def henon_stream(steps, seed=0):
    """States of the Henon map driven by a small random input, and the inputs."""
    rng = np.random.default_rng(seed)
    U = 0.005 * rng.standard_normal((steps, 1))
    X = np.zeros((steps + 1, 2))
    X[0] = [1.0, 0.0]
    plant = Henon()
    for k in range(steps):
        X[k + 1] = plant.step(k, X[k], U[k])
    return X, U


@pytest.mark.parametrize("params", list(SSFBeM._unit_test_params()))
def test_n_active_is_the_snapshots_count_of_active_rules(params):
    learner = SSFBeM(**params)
    rng = np.random.default_rng(1)
    assert learner.n_active(np.zeros(2)) == 0  # no rule yet
    X, U = henon_stream(300)
    counts = []
    for k in range(300):
        learner.learn_one(X[k], U[k], X[k + 1])
        rb = learner.rule_base()
        probes = np.vstack([X[k + 1], X[k + 1] + 0.05 * rng.standard_normal((3, 2)),
                            [[5.0, 5.0]]])  # the last one lies beyond every granule
        for x in probes:
            counts.append(learner.n_active(x))
            assert counts[-1] == rb.active(x).size
    assert max(counts) >= 2 and min(counts) == 0


def test_n_active_after_predict_one_reuses_its_evaluation(monkeypatch):
    learner = SSFBeM(rho=0.2, rls_update="active")
    X, U = henon_stream(100)
    for k in range(100):
        learner.learn_one(X[k], U[k], X[k + 1])
    calls = []
    evaluate = ssfbem.granules.evaluate
    monkeypatch.setattr(ssfbem.granules, "evaluate", lambda *a: calls.append(1) or evaluate(*a))
    learner.predict_one(X[100], np.zeros(1))
    learner.n_active(X[100])
    assert len(calls) == 1


def closed_loop(learner=None):
    learner = learner or efuzzy.make("learner", "ss-fbem", rho=0.3)
    return ClosedLoop(Henon(), learner, PDCController(PerRuleLQR()), (500, 540))


def test_the_loop_takes_a_snapshot_only_where_the_controller_acts():
    loop = closed_loop()
    taken = []
    snapshot = loop.learner.rule_base
    loop.learner.rule_base = lambda: taken.append(loop.k) or snapshot()
    for _ in range(560):
        loop.step()
    assert taken == list(range(500, 540))


class Delegate(Learner):
    """An SS-FBeM seen only through the abstract Learner interface (``n_active`` is the
    interface's default, from the snapshot)."""

    def __init__(self, rho=0.3):
        self.rho = rho
        self._inner = SSFBeM(rho=rho)

    def learn_one(self, x, u, x_next):
        self._inner.learn_one(x, u, x_next)

    def predict_one(self, x, u):
        return self._inner.predict_one(x, u)

    def rule_base(self):
        return self._inner.rule_base()

    @property
    def n_rules(self):
        return self._inner.n_rules


def test_a_learner_with_the_default_n_active_gives_the_same_records():
    ours, theirs = closed_loop(), closed_loop(Delegate())
    assert type(theirs.learner).n_active is Learner.n_active
    for _ in range(560):
        a, b = ours.step(), theirs.step()
        assert (a["rules"], a["active"]) == (b["rules"], b["active"])
        np.testing.assert_array_equal(a["u"], b["u"])
    assert a["active"] > 0


class Jump(Plant):
    """Measures ``y0`` at k = 0 and jumps to ``x1`` at the first step."""

    n_states, n_inputs = 2, 1

    def __init__(self, x1, y0=(1.0, 0.0)):
        self.x1, self.y0 = x1, y0

    def measure(self, k, x):
        return np.array(self.y0, dtype=float) if k == 0 else x

    def step(self, k, x, u):
        return self.x1


@pytest.mark.parametrize("x1", [
    np.array([1e12, 0.0]), np.array([-1e12, 0.0]), np.array([np.nan, 0.0]),
    np.array([0.0, np.inf]), np.array([2**40, 0]), [1e13, 0.0],
])
def test_a_state_at_or_beyond_the_bound_diverges(x1):
    loop = ClosedLoop(Jump(x1), efuzzy.make("learner", "ss-fbem"), None, None)
    with pytest.raises(DivergenceError, match="diverged"):
        loop.step()


@pytest.mark.parametrize("x1", [
    np.array([0.8e12, 0.8e12]),
    np.array([9.9e11, -9.9e11]), [0.5, 0.5], np.array([2**39, 0]),
])
def test_a_state_below_the_bound_does_not_diverge(x1):
    loop = ClosedLoop(Jump(x1), efuzzy.make("learner", "ss-fbem"), None, None)
    loop.step()
    np.testing.assert_array_equal(loop.x, np.asarray(x1, dtype=float))


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_a_finite_measurement_whose_square_overflows_is_valid():
    loop = ClosedLoop(Jump([0.5, 0.5], y0=(1e200, 0.0)), efuzzy.make("learner", "ss-fbem"),
                      None, None)
    record = loop.step()
    assert not record["skipped"] and loop.skipped == 0
