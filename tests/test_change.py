"""Change detection on per-rule residuals (efuzzy.change) and the learner's response to it."""

import pickle

import numpy as np
import pandas as pd
import pytest
from _streams import henon
from hypothesis import given, settings
from hypothesis import strategies as st

import efuzzy
from efuzzy.change import CHANGE_DETECTORS, ChangeEvent, ResidualCUSUM, make_detector
from efuzzy.errors import ValidationError
from efuzzy.history import columns
from efuzzy.learners import SSFBeM
from efuzzy.prediction import predict_stream

RULES = np.array([0, 1, 2])


def fresh():
    """The per-rule arrays a learner keeps for ``RULES``: count, sum of squares, statistic."""
    return np.zeros(3, np.int64), np.zeros(3), np.zeros(3)


def feed(detector, residuals, state=None):
    """Feed (steps, rules, n) residuals to ``RULES``; the steps at which some rule fired."""
    state = fresh() if state is None else state
    alarms = []
    for k, e in enumerate(residuals):
        out = detector.test(RULES, e, *state)
        detector.commit(out, *state, restart=out.any)
        if out.any:
            alarms.append(k)
    return alarms


def gaussian(steps, scale=1.0, seed=0):
    return scale * np.random.default_rng(seed).normal(size=(steps, RULES.size, 2))


def test_cusum_is_quiet_on_stationary_noise_and_fires_at_a_jump():
    residuals = np.concatenate((gaussian(3000), gaussian(20, scale=10.0, seed=1)))
    alarms = feed(ResidualCUSUM(), residuals)
    assert alarms and alarms[0] in (3000, 3001), alarms


@settings(max_examples=25, deadline=None)
@given(st.floats(1e-6, 1e6), st.integers(0, 2**16))
def test_cusum_is_scale_free(scale, seed):
    residuals = np.concatenate((gaussian(60, seed=seed), gaussian(5, 6.0, seed=seed + 1)))
    assert feed(ResidualCUSUM(), residuals) == feed(ResidualCUSUM(), scale * residuals)


def test_a_rule_is_not_tested_before_its_warmup():
    det = ResidualCUSUM(warmup=30)
    residuals = np.concatenate((gaussian(29), gaussian(1, scale=1e6)))
    assert feed(det, residuals) == []


def test_test_stores_nothing_and_restart_forgets_the_reference():
    det, state = ResidualCUSUM(), fresh()
    feed(det, gaussian(100), state)
    before = pickle.dumps((det, state))
    out = det.test(RULES, 50.0 * np.ones((3, 2)), *state)
    assert all(out.fired) and pickle.dumps((det, state)) == before
    assert [e.rule for e in out.events(7)] == [0, 1, 2] and out.events(7)[0].sample == 7
    det.commit(out, *state, restart=True)
    assert all(not a.any() for a in state)
    assert not det.test(RULES, 1e6 * np.ones((3, 2)), *state).any  # warming up again


def test_the_per_rule_state_is_plain_arrays_of_the_rule_count():
    learner = SSFBeM(rho=0.3, rls_update="active")
    x = henon(300)
    for k in range(300):
        learner.learn_one(x[k], np.zeros(1), x[k + 1])
    capacity = learner._lower.shape[0]
    for name, dtype in (("_ref_count", np.int64), ("_ref_sumsq", float),
                        ("_change_stat", float)):
        arr = getattr(learner, name)
        assert arr.dtype == dtype and arr.shape == (capacity,), name
        assert not arr[learner.n_rules:].any(), name  # unused slots stay zero
    assert learner._ref_count[: learner.n_rules].sum() > 0


def test_unknown_detector_is_rejected_with_the_valid_names():
    with pytest.raises(ValidationError, match="change_detection.*cusum"):
        make_detector("bocpd")
    with pytest.raises(ValidationError, match="change_detection"):
        SSFBeM(change_detection="adwn")
    assert make_detector("off") is None


@pytest.mark.parametrize("kind", ["page-hinkley", "adwin", "kswin"])
def test_river_detectors_fire_on_an_increase(kind):
    pytest.importorskip("river")
    jump_up = np.concatenate((gaussian(140), gaussian(40, scale=10.0, seed=1)))
    alarms = feed(make_detector(kind), jump_up)  # KSWIN tests from 30 + 100 samples on
    assert alarms and 140 <= alarms[0] < 170, alarms


@pytest.mark.parametrize("kind", ["page-hinkley", "adwin"])  # KSWIN tests at level 0.005 each
def test_river_detectors_ignore_a_decrease(kind):  # step: it alarms on noise (benchmarks/)
    pytest.importorskip("river")
    jump_down = np.concatenate((gaussian(300, scale=10.0), gaussian(200, seed=1)))
    assert feed(make_detector(kind), jump_down) == []


@pytest.mark.parametrize("rls_update", ["winner", "active"])
def test_no_detection_on_the_stationary_henon_map(rls_update):
    x = henon(5000)
    learner = SSFBeM(rho=0.3, rls_update=rls_update)
    for k in range(5000):
        learner.learn_one(x[k], np.zeros(1), x[k + 1])
        assert learner.changes == ()
    assert learner.n_changes == 0


def test_an_open_loop_jump_is_detected_and_reopens_the_models():
    plant = efuzzy.make("plant", "henon-tv", constant=[[1500, 1.0], [1500, 0.85]])
    learner = SSFBeM(rho=0.3, rls_update="active")
    x, u, first = np.array([1.0, 0.0]), np.zeros(1), None
    for k in range(1600):
        x_next = plant.step(k, x, u)
        traces = np.trace(learner.covariances(), axis1=1, axis2=2) if learner.n_rules else None
        learner.learn_one(x, u, x_next)
        if learner.changes and first is None:
            first = k
            event = learner.changes[0]
            assert isinstance(event, ChangeEvent) and event.sample == k
            assert event.statistic > ResidualCUSUM().threshold
            after = np.trace(learner.covariances(), axis1=1, axis2=2)
            assert after[event.rule] > traces[event.rule]  # re-opened
        x = x_next
    assert first is not None and 1500 <= first <= 1505, first


def test_the_defaults_are_the_learner_without_detection_bit_for_bit_on_a_stationary_loop():
    runs = [efuzzy.simulate("henon", SSFBeM(rho=0.3, rls_update="active", **params), "lqr",
                            steps=600, control=(500, 600))
            for params in ({}, {"input_model": "known", "change_detection": "off"})]
    assert runs[0].metrics["detections"] == 0
    for col in ("x1", "x2", "u1", "xhat1", "xhat2"):
        assert np.array_equal(runs[0].trajectory[col], runs[1].trajectory[col],
                              equal_nan=True), col
    a, b = (r.loop.learner.rule_base() for r in runs)
    for name in ("lower", "upper"):
        assert np.array_equal(getattr(a.membership, name), getattr(b.membership, name)), name
    for name in ("a0", "A", "B", "revision"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


GAIN_FAULT = {"input_gain": [[560, 1.0], [560, 0.6]]}


@pytest.fixture(scope="module")
def gain_fault():
    plant = efuzzy.make("plant", "henon-tv", **GAIN_FAULT)
    return efuzzy.simulate(plant, SSFBeM(rho=0.3, rls_update="active"), "fuzzy-lyapunov",
                           steps=700, control=(500, 700), change_at=560)


def test_after_a_detection_the_reopened_rules_learn_their_input_matrix(gain_fault):
    traj, learner = gain_fault.trajectory, gain_fault.loop.learner
    fired = {int(r) for s in traj["detection_rules"] if s for r in s.split()}
    B = learner.rule_base().B
    learnt = set(np.flatnonzero(np.any(B != np.array([[1.0], [0.0]]), axis=(1, 2))).tolist())
    # the rules that fired (and the rules sharing their samples) learnt B, towards 0.6 ...
    assert fired and fired <= learnt
    assert np.all(np.abs(B[sorted(fired), 0, 0] - 0.6) < 0.25)
    # ... and the rest of the rule base, far from the fault's data, holds the known B exactly
    assert len(learnt) <= learner.n_rules // 2


def test_when_b_becomes_a_parameter_the_untested_rules_can_learn_it_too():
    """At the first detection B^i becomes a parameter: the rules that fired re-open, and so
    do the rules still warming up (never tested, so nothing vouches for their B^i); the
    tested rules away from the sample keep the known B (a zero input block of P)."""
    plant = efuzzy.make("plant", "henon-tv", **GAIN_FAULT)
    learner = SSFBeM(rho=0.3, rls_update="active")
    ctl = efuzzy.OnlineController(learner, "fuzzy-lyapunov", n_states=2, n_inputs=1)
    warmup = ResidualCUSUM().warmup
    x = plant.x0
    for k in range(700):
        revision = learner.rule_base().revision.copy()
        u = ctl.step(x, control=k >= 500)
        if learner.n_rules and learner.covariances().shape[1] > 3:  # phi = [1, x, u]: B learnt
            break
        x = plant.step(k, x, u)
    else:
        pytest.fail("no detection opened the input matrix")
    fired = {event.rule for event in learner.changes}
    opened = learner.covariances()[: len(revision), 3, 3] > 0
    tested = revision - 1 >= warmup  # a rule's first sample creates it and is not tested
    assert fired and all(opened[sorted(fired)])
    assert np.all(opened[~tested]) and (~tested).any()
    assert not opened[tested].all()


def test_detections_are_trajectory_events_and_metrics(gain_fault):
    traj, metrics = gain_fault.trajectory, gain_fault.metrics
    assert metrics["detections"] == gain_fault.loop.learner.n_changes == traj["detections"].sum()
    hits = traj[traj["detections"] > 0]
    assert metrics["first_detection"] == hits["k"].iloc[0] > 560
    assert np.all(hits["detection_statistic"] > 0) and np.all(hits["detection_rules"] != "")
    quiet = traj[traj["detections"] == 0]
    assert quiet["detection_statistic"].isna().all() and (quiet["detection_rules"] == "").all()


def test_the_change_metrics_count_from_the_change(gain_fault):
    m = gain_fault.metrics
    assert m["recovery_steps"] == 500 + m["settling_steps"] - 560 > 0
    assert m["detection_delay"] == m["first_detection"] - 560 >= 0
    assert m["detections_before_change"] == 0
    quiet = efuzzy.simulate("henon", SSFBeM(rho=0.3, rls_update="active"), "lqr", steps=600,
                            control=(500, 600), change_at=550).metrics
    assert quiet["recovery_steps"] == 0  # settled before the "change" and never left the band
    assert quiet["detection_delay"] is None and quiet["detections_before_change"] == 0
    late = efuzzy.simulate("henon", SSFBeM(rho=0.3, rls_update="active"), "lqr", steps=620,
                           control=(500, 600), change_at=600).metrics
    assert late["settling_steps"] is not None and late["recovery_steps"] is None


@pytest.mark.parametrize("change_at", [-1, 700, 2.5])
def test_a_change_step_outside_the_run_is_refused(change_at):
    with pytest.raises(ValidationError, match="change_at"):
        efuzzy.simulate("henon", SSFBeM(), None, steps=700, control=None, change_at=change_at)


def test_the_user_loop_logs_the_detections_simulate_records(gain_fault):
    plant = efuzzy.make("plant", "henon-tv", **GAIN_FAULT)
    ctl = efuzzy.OnlineController(SSFBeM(rho=0.3, rls_update="active"), "fuzzy-lyapunov")
    x = np.asarray(plant.x0, float)
    for k in range(700):
        u = ctl.step(x, control=500 <= k < 700)
        x = plant.step(k, x, u)
    log, traj = ctl.log, gain_fault.trajectory
    assert list(log.columns) == list(traj.columns)
    for col in ("x1", "x2", "u1", "detections", "detection_rules", "detection_statistic"):
        pd.testing.assert_series_equal(log[col], traj[col])
    assert log["detections"].sum() == ctl.learner.n_changes > 0


def test_the_prediction_stream_logs_an_open_loop_detection():
    plant = efuzzy.make("plant", "henon-tv", constant=[[1500, 1.0], [1500, 0.85]])
    res = predict_stream(plant, SSFBeM(rho=0.3, rls_update="active"), 1600)
    traj = res.trajectory
    assert list(traj.columns) == columns(2, 1)
    hits = traj[traj["detections"] > 0]
    assert len(hits) and 1500 < hits["k"].iloc[0] <= 1506
    assert hits["detection_statistic"].gt(ResidualCUSUM().threshold).all()


def test_a_learner_without_a_detector_logs_no_detection():
    learner = efuzzy.make("learner", "rls-affine")
    res = efuzzy.simulate("henon", learner, None, steps=50, control=None)
    assert learner.changes == () and res.metrics["detections"] == 0
    assert res.metrics["first_detection"] is None
    assert (res.trajectory["detection_rules"] == "").all()


def test_the_adaptive_input_model_needs_an_input_matrix_for_several_inputs():
    with pytest.raises(ValidationError, match="input_model='adaptive'.*input_matrix"):
        SSFBeM().learn_one(np.zeros(2), np.zeros(2), np.zeros(2))
    learner = SSFBeM(input_matrix=np.eye(2))
    learner.learn_one(np.zeros(2), np.zeros(2), np.ones(2))
    assert learner.n_rules == 1


FAULTS = {
    "actuator": ({"constant": [[550, 1.0], [550, 0.85]],
                  "input_gain": [[550, 1.0], [550, 0.6]]}, 550, 25),
    "constant": ({"constant": [[560, 1.0], [560, 1.15]]}, 560, 15),
    "effectiveness": ({"input_gain": [[560, 1.0], [560, 0.6]]}, 560, 20),
}


@pytest.mark.parametrize("designer", ["fuzzy-lyapunov", "lqr"])
@pytest.mark.parametrize("case", sorted(FAULTS))
def test_default_learner_recovers_from_an_abrupt_change_during_control(case, designer):
    schedule, change_at, limit = FAULTS[case]
    plant = efuzzy.make("plant", "henon-tv", **schedule)
    res = efuzzy.simulate(plant, SSFBeM(rho=0.3, rls_update="active"), designer,
                          steps=700, control=(500, 700))
    settled = res.metrics["settling_steps"]
    assert settled is not None and 500 + settled - change_at <= limit, res.metrics
    assert res.metrics["first_detection"] > change_at


def test_every_detector_name_builds_a_learner_that_learns():
    x = henon(200)
    for name in CHANGE_DETECTORS:
        if name not in ("off", "cusum"):
            pytest.importorskip("river")
        learner = SSFBeM(change_detection=name)
        for k in range(200):
            learner.learn_one(x[k], np.zeros(1), x[k + 1])
        assert learner.clone().change_detection == name
        assert pickle.loads(pickle.dumps(learner)).n_samples == 200
