"""State: learners, designers, solvers and whole closed loops pickle and resume bit for bit."""

from __future__ import annotations

import math
import pickle
import subprocess
import sys

import numpy as np
import pytest
from _streams import henon

import efuzzy
from efuzzy.controller import PDCController
from efuzzy.learners.ssfbem import SSFBeM
from efuzzy.loop import ClosedLoop
from efuzzy.registry import get, names
from efuzzy.solvers.chain import SolverChain
from efuzzy.testing.checks_designer import henon_rule_base, multi_input_rule_base
from efuzzy.testing.faults import FaultySolver, SensorFaults

U0 = np.zeros(1)




def _arrays_equal(a, b) -> bool:
    """Every attribute of two objects equal, numpy arrays bit for bit."""
    if a.__dict__.keys() != b.__dict__.keys():
        return False
    for key, va in a.__dict__.items():
        vb = b.__dict__[key]
        if isinstance(va, np.ndarray):
            if not np.array_equal(va, vb, equal_nan=True):
                return False
        elif not isinstance(va, (float, int, str, bool, type(None), tuple)):
            continue
        elif va != vb and not (isinstance(va, float) and math.isnan(va) and math.isnan(vb)):
            return False
    return True


@pytest.mark.parametrize("params", list(SSFBeM._unit_test_params()), ids=str)
def test_every_learner_configuration_resumes_from_a_pickle_bit_for_bit(params):
    x = henon(300)
    learner = SSFBeM(**params)
    for k in range(150):
        learner.learn_one(x[k], U0, x[k + 1])
    restored = pickle.loads(pickle.dumps(learner))
    assert _arrays_equal(learner, restored)
    for k in range(150, 300):
        a, b = learner.predict_one(x[k], U0), restored.predict_one(x[k], U0)
        assert np.array_equal(a, b)
        learner.learn_one(x[k], U0, x[k + 1])
        restored.learn_one(x[k], U0, x[k + 1])
    assert _arrays_equal(learner, restored)


def _designer_cases():
    for name in names("designer"):
        cls = get("designer", name)
        for i, params in enumerate(cls._unit_test_params()):
            yield pytest.param(cls, params, id=f"{name}[{i}]")


@pytest.mark.parametrize("cls, params", list(_designer_cases()))
def test_every_designer_pickles_after_designing_and_designs_identically(cls, params):
    designer = cls(**params)
    rb = henon_rule_base()
    first = designer.design(rb, np.array([0.2, 0.05]), np.array([0]))
    restored = pickle.loads(pickle.dumps(designer))
    a = designer.design(rb, np.array([-0.1, 0.02]), np.array([0]))
    b = restored.design(rb, np.array([-0.1, 0.02]), np.array([0]))
    assert a.certified == b.certified and a.status == b.status
    if a.certified:
        assert np.array_equal(a.K, b.K) and np.array_equal(a.u0, b.u0)
    assert first.certified or first.message


SOLVERS = [pytest.param(name, {}, id=name) for name in names("solver")
           if get("solver", name).available()]
SOLVERS += [pytest.param(name, {"dpp": True}, id=f"{name}-dpp") for name in ("clarabel", "scs")]


@pytest.mark.parametrize("name, params", SOLVERS)
def test_every_solver_pickles_after_a_solve_and_solves_identically(name, params):
    designer = efuzzy.make("designer", "fuzzy-lyapunov")
    rb = multi_input_rule_base()
    first = designer.formulate(rb, np.array([0.1, 0.0, 0.1]), np.array([0, 1]))
    second = designer.formulate(rb, np.array([0.2, -0.1, 0.0]), np.array([0, 1]))
    solver = efuzzy.make("solver", name, **params)
    solver.solve(first)  # builds whatever persistent state the backend keeps
    restored = pickle.loads(pickle.dumps(solver))
    a, b = solver.solve(second), restored.solve(second)
    assert a.status is b.status and np.array_equal(a.y, b.y)


def test_fault_injectors_pickle_with_their_random_state():
    designer = efuzzy.make("designer", "fuzzy-lyapunov")
    problem = designer.formulate(henon_rule_base(), np.array([0.2, 0.05]), np.array([0]))
    solver = FaultySolver(rate=0.5, faults=["garbage", "timeout"], seed=9)
    for _ in range(5):
        solver.solve(problem)
    restored = pickle.loads(pickle.dumps(solver))
    for _ in range(10):
        a, b = solver.solve(problem), restored.solve(problem)
        assert a.native_status == b.native_status and (
            a.y is None and b.y is None or np.array_equal(a.y, b.y))
    assert solver.injected == restored.injected
    plant = pickle.loads(pickle.dumps(SensorFaults("henon", rate=0.3, seed=2)))
    faulty = [k for k in range(50) if plant.is_faulty(k)]
    assert faulty and all(not np.isfinite(plant.measure(k, np.ones(2))).all() for k in faulty)


def _loop(kind: str) -> ClosedLoop:
    if kind == "paper":
        plant, designer, solver, kw = "henon", "fuzzy-lyapunov", None, {}
    elif kind == "faults":
        plant = SensorFaults("henon", rate=0.05, seed=1)
        designer = "fuzzy-lyapunov"
        solver = SolverChain([FaultySolver(rate=0.4, seed=2), FaultySolver(rate=0.4, seed=3)])
        kw = {"on_invalid": "skip", "measurement_noise": 1e-4, "process_noise": 1e-4,
              "seed": 5}
    else:
        plant, designer, solver, kw = "henon", "common-p", efuzzy.make(
            "solver", "scs", dpp=True), {}
    return ClosedLoop(efuzzy.make("plant", plant) if isinstance(plant, str) else plant,
                      efuzzy.make("learner", "ss-fbem", rho=0.3),
                      PDCController(efuzzy.make("designer", designer), solver),
                      control=(500, 560), **kw)


def _same_record(a: dict, b: dict) -> bool:
    for key in ("k", "rules", "active", "skipped"):
        if a[key] != b[key]:
            return False
    for key in ("x", "e", "u", "u_linear"):
        if not np.array_equal(a[key], b[key]):
            return False
    if (a["estimate"] is None) != (b["estimate"] is None) or (
            a["estimate"] is not None and not np.array_equal(a["estimate"], b["estimate"])):
        return False
    da, db = a["design"], b["design"]
    if (da is None) != (db is None):
        return False
    return da is None or (da.status == db.status and da.n_designed == db.n_designed
                          and np.array_equal(da.margin, db.margin, equal_nan=True)
                          and da.input_bound == db.input_bound)


@pytest.mark.parametrize("kind", ["paper", "faults", "common-p-scs-dpp"])
def test_a_closed_loop_resumed_from_a_pickle_replays_the_uninterrupted_run(kind):
    loop = _loop(kind)
    for _ in range(525):  # stop in the middle of the control window
        loop.step()
    restored = pickle.loads(pickle.dumps(loop))
    for _ in range(35):
        a, b = loop.step(), restored.step()
        assert _same_record(a, b), f"resumed run differs at k={a['k']}"
    assert pickle.dumps(loop.learner) == pickle.dumps(restored.learner)


RESUME = """
import pickle, sys
loop = pickle.loads(sys.stdin.buffer.read())
sys.stdout.buffer.write(pickle.dumps([loop.step() for _ in range(20)]))
"""


def test_a_pickled_closed_loop_resumes_in_a_fresh_process():
    loop = _loop("faults")
    for _ in range(530):
        loop.step()
    blob = pickle.dumps(loop)
    out = subprocess.run([sys.executable, "-c", RESUME], input=blob, capture_output=True,
                         timeout=120, check=True)
    theirs = pickle.loads(out.stdout)
    ours = [loop.step() for _ in range(20)]
    assert all(_same_record(a, b) for a, b in zip(ours, theirs, strict=True))


def _faulty_run(seed: int):
    chain = SolverChain([FaultySolver(rate=0.5, seed=seed), FaultySolver(rate=0.5, seed=seed)])
    res = efuzzy.simulate(SensorFaults("henon", rate=0.05, seed=seed),
                          efuzzy.make("learner", "ss-fbem", rho=0.3), "fuzzy-lyapunov", chain,
                          steps=560, control=(500, 560), measurement_noise=1e-4, seed=seed,
                          on_invalid="skip")
    return res.trajectory.drop(columns="solve_time")  # wall time, never reproducible


def test_the_same_seed_replays_a_faulty_noisy_run_bit_for_bit():
    a, b, c = _faulty_run(1), _faulty_run(1), _faulty_run(2)
    assert a.equals(b)
    assert not a.equals(c)
