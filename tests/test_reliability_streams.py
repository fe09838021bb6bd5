"""Stream faults (NaN / inf / missing samples) and per-step history kept only when asked for.

A rejected sample must leave the learner bit for bit as if it had never arrived, in the closed
loop (:class:`efuzzy.loop.ClosedLoop`) and in the prediction experiment
(:func:`efuzzy.prediction.predict_stream`).
"""

from __future__ import annotations

import pickle
import tracemalloc

import numpy as np
import pandas as pd
import pytest

import efuzzy
from efuzzy.controller import PDCController
from efuzzy.errors import DivergenceError, EfuzzyError, ValidationError
from efuzzy.learners.ssfbem import SSFBeM
from efuzzy.loop import ClosedLoop
from efuzzy.prediction import predict_stream
from efuzzy.study.kinds import prediction as run_experiment
from efuzzy.testing.faults import SensorFaults

from _designers import PerRuleLQR


def _state(learner) -> bytes:
    return pickle.dumps(learner)


def _valid_pairs_learner(x: np.ndarray, u: np.ndarray, valid: np.ndarray, **params):
    """A learner fed only the transitions whose two samples are both valid."""
    ref = SSFBeM(**params)
    for k in range(1, x.shape[0]):
        if valid[k - 1] and valid[k]:
            ref.learn_one(x[k - 1], u[k - 1], x[k])
    return ref


# ----------------------------------------------------------------------------- closed loop
def test_closed_loop_raises_on_a_missing_sample_by_default_and_changes_nothing():
    plant = SensorFaults("henon", rate=0.1, seed=3)
    first = next(k for k in range(100) if plant.is_faulty(k))
    loop = ClosedLoop(plant, SSFBeM(rho=0.3), control=None)
    for _ in range(first):
        loop.step()
    before = _state(loop.learner)
    with pytest.raises(ValidationError, match=f"measurement at k={first}.*on_invalid='skip'"):
        loop.step()
    assert _state(loop.learner) == before and loop.k == first


@pytest.mark.parametrize("values, all_entries", [(("nan",), False), (("inf", "-inf"), True)])
def test_closed_loop_skips_and_counts_and_a_skipped_sample_changes_nothing(values, all_entries):
    plant = SensorFaults("henon", rate=0.08, values=values, seed=11, all_entries=all_entries)
    loop = ClosedLoop(plant, SSFBeM(rho=0.3), PDCController(PerRuleLQR()), control=(300, 360),
                      on_invalid="skip")
    faulty = [k for k in range(360) if plant.is_faulty(k)]
    assert len(faulty) > 10
    records = []
    for k in range(360):
        touched = k in faulty or k - 1 in faulty  # no transition touching a bad sample is learnt
        before = _state(loop.learner) if touched else None
        records.append(loop.step())
        if touched:
            assert _state(loop.learner) == before, f"a skipped sample changed the learner (k={k})"
        if k in faulty and 300 <= k < 360:  # the controller holds its input, no redesign
            assert records[-1]["design"] is None
            assert np.array_equal(records[-1]["u"], records[-2]["u"])
    assert loop.skipped == len(faulty)
    assert [r["k"] for r in records if r["skipped"]] == faulty
    x = np.array([r["x"] for r in records])
    u = np.array([r["u"] for r in records])
    valid = np.array([not r["skipped"] for r in records])
    ref = _valid_pairs_learner(x, u, valid, rho=0.3)
    assert _state(ref) == _state(loop.learner), "not as if the bad samples never arrived"


def test_simulate_reports_skipped_samples():
    res = efuzzy.simulate(SensorFaults("henon", rate=0.05, seed=2), "ss-fbem", PerRuleLQR(),
                          steps=560, control=(500, 560), on_invalid="skip")
    faulty = res.trajectory["skipped"].to_numpy()
    assert res.metrics["skipped"] == faulty.sum() > 0
    assert np.isnan(res.trajectory.loc[faulty, "xhat1"]).all()


# ------------------------------------------------------------------------------ prediction
def test_prediction_raises_on_a_missing_sample_by_default():
    plant = SensorFaults("henon", rate=0.05, seed=1)
    first = next(k for k in range(200) if plant.is_faulty(k))
    with pytest.raises(ValidationError, match=f"measurement at k={first}"):
        predict_stream(plant, "ss-fbem", steps=200)


def test_prediction_skips_missing_samples_as_if_they_never_arrived():
    steps = 600
    plant = SensorFaults("henon", rate=0.05, seed=4)
    learner = SSFBeM(rho=0.2)
    res = predict_stream(plant, learner, steps=steps, on_invalid="skip")
    traj = res.trajectory
    faulty = np.array([plant.is_faulty(k) for k in range(steps + 2)])
    assert res.metrics["skipped"] == faulty.sum() > 0
    assert traj["skipped"].tolist() == faulty[: steps + 1].tolist()
    x = np.vstack([traj[["x1", "x2"]].to_numpy(), [np.nan, np.nan]])
    x[-1] = plant.step(steps, x[-2], np.zeros(1))
    # no estimate is made from a bad sample; the others are scored against the true state
    xhat = traj[["xhat1", "xhat2"]].to_numpy()
    assert np.isnan(xhat[traj["skipped"].to_numpy()]).all()
    error = np.linalg.norm(x[1:] - xhat, axis=1)[1:]
    assert res.metrics["rmse"] == pytest.approx(np.nanmean(error), rel=1e-12)
    ref = _valid_pairs_learner(x, np.zeros((steps + 2, 1)), ~faulty, rho=0.2)
    assert _state(ref) == _state(learner)


def test_prediction_without_faults_is_unchanged_by_the_skip_policy():
    a = predict_stream("henon", SSFBeM(rho=0.3), steps=300)
    b = predict_stream("henon", SSFBeM(rho=0.3), steps=300, on_invalid="skip")
    assert a.metrics["rmse"] == b.metrics["rmse"] and b.metrics["skipped"] == 0
    pd.testing.assert_frame_equal(a.trajectory, b.trajectory)


@pytest.mark.filterwarnings("ignore:overflow:RuntimeWarning")
def test_a_diverging_plant_is_a_documented_error():
    with pytest.raises(DivergenceError, match="must be finite") as info:
        predict_stream(efuzzy.make("plant", "henon", alpha=3.0), "ss-fbem", steps=100)
    assert isinstance(info.value, EfuzzyError) and isinstance(info.value, FloatingPointError)


@pytest.mark.filterwarnings("ignore:overflow:RuntimeWarning")
def test_a_closed_loop_that_diverges_at_once_is_recorded_not_raised():
    res = efuzzy.simulate("henon", "ss-fbem", steps=10, control=None, x0=[1e300, 1e300])
    assert res.metrics["diverged_at"] == 0 and len(res.trajectory) == 0
    assert np.isnan(res.metrics["rmse"]) and res.metrics["rules"] == 0
    res = efuzzy.simulate("henon", "ss-fbem", PerRuleLQR(), steps=10, control=(0, 10),
                          x0=[1e300, 1e300])
    assert res.metrics["diverged_at"] == 0 and res.metrics["settling_steps"] is None
    assert res.metrics["energy"] == float("inf")


def test_the_prediction_experiment_takes_the_policy():
    config = {"experiment": "prediction",
              "plugins": {"plant": {"name": "henon", "params": {}},
                          "learner": {"name": "ss-fbem", "params": {"rho": 0.4}}},
              "params": {"steps": 50, "history": False, "on_invalid": "skip"}}
    assert run_experiment(config, 0) == {**run_experiment(
        {**config, "params": {**config["params"], "on_invalid": "raise"}}, 0), "skipped": 0}


# --------------------------------------------------------------------------------- history
@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_history_streamed_to_disk_in_chunks_equals_the_in_memory_table(tmp_path, suffix):
    plant = SensorFaults("henon", rate=0.05, seed=4)
    memory = predict_stream(plant, SSFBeM(rho=0.2), steps=250, on_invalid="skip")
    path = tmp_path / f"history{suffix}"
    path.write_text("stale")  # an old file is replaced, never appended to
    disk = predict_stream(plant, SSFBeM(rho=0.2), steps=250, on_invalid="skip", history=path,
                          chunk_rows=7)
    assert disk.trajectory is None and disk.history_path == path
    assert disk.metrics == memory.metrics
    if suffix == ".parquet":
        table = pd.read_parquet(path)
    else:  # CSV has no empty string: the empty texts come back as NaN
        text = {"design_message": str, "detection_rules": str}
        table = pd.read_csv(path, dtype=text).fillna(dict.fromkeys(text, ""))
    pd.testing.assert_frame_equal(table, memory.trajectory, check_dtype=suffix == ".parquet")


def test_no_history_keeps_no_table_and_gives_the_same_metrics():
    off = predict_stream("henon", SSFBeM(rho=0.3), steps=300, history=False)
    on = predict_stream("henon", SSFBeM(rho=0.3), steps=300)
    assert off.trajectory is None and off.history_path is None and off.metrics == on.metrics


@pytest.mark.parametrize("history", [3, "history.txt", "/proc/no-such-dir/history.parquet"])
def test_bad_history_targets_are_rejected_naming_the_argument(history):
    with pytest.raises(ValidationError, match="history"):
        predict_stream("henon", "ss-fbem", steps=5, history=history)


def _peak(steps: int, history) -> int:
    learner = SSFBeM(rho=0.6)
    predict_stream("henon", SSFBeM(rho=0.6), steps=3, history=history)  # imports, caches
    tracemalloc.start()
    try:
        predict_stream("henon", learner, steps=steps, history=history, chunk_rows=100)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_without_history_memory_does_not_grow_with_the_stream(tmp_path):
    short, long = _peak(400, False), _peak(2_400, False)
    assert long - short < 16_000, f"peak grew by {long - short} bytes for 2,000 more steps"
    kept = _peak(2_400, True)
    streamed = _peak(2_400, tmp_path / "h.parquet")
    assert kept - long > 2_400 * 8 * 8  # the in-memory table costs >= 8 floats per step ...
    assert streamed - long < (kept - long) / 2  # ... a streamed one only its chunks
