"""The one-step prediction experiment of Table 1 (section 4.2, eq. (rmsee))."""

from __future__ import annotations

import numpy as np
import pytest

import efuzzy
from efuzzy.errors import EfuzzyError, ValidationError
from efuzzy.learners.ssfbem import SSFBeM
from efuzzy.metrics import rmse
from efuzzy.prediction import granule_table, predict_stream
from efuzzy.study.kinds import prediction as run_experiment


def _manual(rho: float, steps: int, counts: list | None = None):
    """The protocol written out: learn at k = 0, then predict-before-learn for k = 1..k_f
    (``counts`` receives the rule count each prediction is made with)."""
    plant = efuzzy.make("plant", "henon")
    learner = SSFBeM(rho=rho)
    x, u = plant.x0, np.zeros(1)
    actual, estimate = [], []
    for k in range(steps + 1):
        x_next = plant.step(k, x, u)
        if counts is not None:
            counts.append(learner.n_rules)
        if k >= 1:
            estimate.append(learner.predict_one(x, u))
            actual.append(x_next)
        learner.learn_one(x, u, x_next)
        x = x_next
    return learner, np.array(actual), np.array(estimate)


def test_a_priori_protocol_and_rmse_match_a_hand_written_loop():
    learner, actual, estimate = _manual(0.3, 120)
    res = predict_stream("henon", SSFBeM(rho=0.3), steps=120)
    assert res.metrics["rules"] == learner.n_rules
    assert res.metrics["rmse"] == pytest.approx(rmse(actual, estimate), rel=1e-12)
    traj = res.trajectory
    assert len(traj) == 121 and traj["k"].tolist() == list(range(121))
    assert np.isnan(traj.loc[0, "xhat1"])
    np.testing.assert_allclose(traj[["xhat1", "xhat2"]].to_numpy()[1:], estimate, rtol=1e-12)
    # eq. (rmsee) is the mean of the per-step Euclidean errors over k = 1..k_f
    error = np.linalg.norm(actual - traj[["xhat1", "xhat2"]].to_numpy()[1:], axis=1)
    assert error.mean() == pytest.approx(res.metrics["rmse"], rel=1e-12)
    np.testing.assert_array_equal(traj[["x1", "x2"]].to_numpy()[2:], actual[:-1])


def test_a_posteriori_would_differ():
    """Guard against predicting after learning: the error must be a true prediction error."""
    res = predict_stream("henon", SSFBeM(rho=0.3), steps=60)
    learner, actual, _ = _manual(0.3, 60)
    post = np.array([learner.predict_one(x, np.zeros(1)) for x in
                     res.trajectory[["x1", "x2"]].to_numpy()[1:]])
    assert rmse(actual, post) < res.metrics["rmse"]


def test_trajectory_states_follow_the_plant_and_rules_grow_to_the_final_count():
    res = predict_stream("henon", SSFBeM(rho=0.3), steps=50)
    plant = efuzzy.make("plant", "henon")
    states = res.trajectory[["x1", "x2"]].to_numpy()
    np.testing.assert_allclose(states[0], plant.x0)
    for k in range(50):
        np.testing.assert_allclose(states[k + 1], plant.step(k, states[k], np.zeros(1)))
    rules = res.trajectory["rules"].to_numpy()
    counts = []  # the rules each a-priori estimate is made with
    learner, _, _ = _manual(0.3, 50, counts)
    assert rules.tolist() == counts and rules[0] == 0 and rules[1] == 1
    assert res.metrics["rules"] == res.rule_base.n_rules == learner.n_rules >= rules[-1]


def test_granule_table_holds_supports_in_state_coordinates():
    learner = SSFBeM(rho=0.2, coordinates="minmax", bounds=[[-1.5, 1.5], [-0.5, 0.5]])
    res = predict_stream("henon", learner, steps=100)
    table = granule_table(res.rule_base)
    assert list(table.columns) == ["rule", "l1", "L1", "l2", "L2"]
    assert len(table) == res.metrics["rules"]
    states = res.trajectory[["x1", "x2"]].to_numpy()
    inside = ((states[:, None, 0] >= table["l1"].to_numpy() - 1e-12)
              & (states[:, None, 0] <= table["L1"].to_numpy() + 1e-12)
              & (states[:, None, 1] >= table["l2"].to_numpy() - 1e-12)
              & (states[:, None, 1] <= table["L2"].to_numpy() + 1e-12))
    assert inside.any(axis=1).all(), "every learnt state lies in some granule's support"


def test_bad_arguments_raise_naming_them():
    with pytest.raises(ValidationError, match="steps"):
        predict_stream("henon", "ss-fbem", steps=0)
    with pytest.raises(ValidationError, match="x0"):
        predict_stream("henon", "ss-fbem", steps=5, x0=[1.0, np.nan])


class _Silent(SSFBeM):
    def predict_one(self, x, u):
        return None


def test_a_learner_without_estimate_is_an_error():
    with pytest.raises(EfuzzyError, match="no estimate at k=1"):
        predict_stream("henon", _Silent(), steps=3)


def test_experiment_returns_metrics_and_artifacts_only_when_asked():
    config = {"experiment": "prediction",
              "plugins": {"plant": {"name": "henon", "params": {}},
                          "learner": {"name": "ss-fbem", "params": {"rho": 0.4}}},
              "params": {"steps": 40, "history": False, "on_invalid": "raise"}}
    out = run_experiment(config, 0)
    assert set(out) == {"rules", "rmse"}
    config["params"]["history"] = True
    out = run_experiment(config, 0)
    assert set(out) == {"rules", "rmse", "trajectory", "granules"}
    assert len(out["trajectory"]) == 41 and len(out["granules"]) == out["rules"]
