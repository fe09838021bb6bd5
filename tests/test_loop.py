import control
import numpy as np
import pandas as pd
import pytest

import efuzzy
from efuzzy.errors import ValidationError
from efuzzy.loop import ClosedLoop
from efuzzy.plant import Plant
from efuzzy.plants import Henon
from efuzzy.simulation import prepare_simulation
from efuzzy.types import RuleBase

from _designers import PerRuleLQR

BANDS = (0.0256, 0.0077)


def run(**kw):
    kw.setdefault("bands", BANDS)
    learner = kw.pop("learner", efuzzy.make("learner", "ss-fbem", rho=0.3))
    return efuzzy.simulate("henon", learner, PerRuleLQR(), **kw)


def test_trajectory_and_metrics_shape():
    res = run(steps=560, control=(500, 560))
    traj = res.trajectory
    assert len(traj) == 560 and list(traj["k"]) == list(range(560))
    for col in ("x1", "x2", "u1", "u_lin1", "rules", "active", "design", "margin",
                "solve_time", "xhat1", "xhat2"):
        assert col in traj
    assert (traj["u1"].iloc[:500] == 0).all() and (traj["design"].iloc[:500] == "off").all()
    for key in ("rules", "rmse", "settling_steps", "energy", "max_abs_u", "max_abs_u_linear",
                "certified_fraction"):
        assert key in res.metrics


def test_henon_settles_then_chaos_returns():
    res = run(steps=700, control=(500, 600))
    m = res.metrics
    assert m["settling_steps"] is not None and m["settling_steps"] < 30
    x = res.trajectory[["x1", "x2"]].to_numpy()
    inside = np.all(np.abs(x) <= BANDS, axis=1)
    assert inside[500 + m["settling_steps"] : 600].all()
    assert not inside[620:].all()  # control off: the orbit leaves the band again


def test_energy_and_settling_are_taken_over_the_control_window():
    res = run(steps=620, control=(500, 600))
    x = res.trajectory[["x1", "x2"]].to_numpy()[500:600]
    assert res.metrics["energy"] == pytest.approx(float(np.sum(x**2)))


def test_same_seed_same_trajectory_bit_for_bit():
    a = run(steps=540, control=(500, 540), measurement_noise=1e-3, seed=3).trajectory
    b = run(steps=540, control=(500, 540), measurement_noise=1e-3, seed=3).trajectory
    assert a.equals(b)


def test_python_control_system_is_a_plant():
    henon = control.nlsys(
        lambda t, x, u, p: [x[1] + 1.0 - 1.4 * x[0] * x[0] + u[0], 0.3 * x[0]], None,
        inputs=1, states=2, outputs=2, dt=True,
    )
    ours = run(steps=530, control=(500, 530))
    theirs = efuzzy.simulate(henon, efuzzy.make("learner", "ss-fbem", rho=0.3), PerRuleLQR(),
                             steps=530, control=(500, 530), x0=[1.0, 0.0], bands=BANDS)
    np.testing.assert_allclose(theirs.trajectory["x1"], ours.trajectory["x1"])


class SealedHenon(Plant):
    """A plant whose internals raise unless the loop is inside ``step``."""

    n_states, n_inputs = 2, 1

    def __init__(self):
        object.__setattr__(self, "_inner", Henon())
        object.__setattr__(self, "_stepping", False)

    def __getattribute__(self, name):
        if name == "_inner" and not object.__getattribute__(self, "_stepping"):
            raise AssertionError("plant internals touched outside step()")
        return object.__getattribute__(self, name)

    @property
    def x0(self):
        return np.array([1.0, 0.0])

    def step(self, k, x, u):
        object.__setattr__(self, "_stepping", True)
        try:
            return self._inner.step(k, x, u)
        finally:
            object.__setattr__(self, "_stepping", False)


def test_designer_is_never_handed_the_plant():
    seen = []

    class Spy(PerRuleLQR):
        def design(self, rule_base, x, rules, solver=None):
            seen.append((type(rule_base), type(x), type(rules), solver))
            return super().design(rule_base, x, rules, solver)

    res = efuzzy.simulate(SealedHenon(), efuzzy.make("learner", "ss-fbem", rho=0.3), Spy(),
                          steps=540, control=(500, 540), bands=BANDS)
    assert seen and all(t[0] is RuleBase and t[1] is np.ndarray and t[3] is None for t in seen)
    assert res.metrics["settling_steps"] is not None


def test_window_outside_run_is_rejected():
    with pytest.raises(ValidationError, match="control must be"):
        run(steps=100, control=(50, 200))


def test_divergence_before_the_window_is_measured_not_raised():
    res = efuzzy.simulate(efuzzy.make("plant", "henon", alpha=3.0), "ss-fbem", PerRuleLQR(),
                          steps=600, control=(500, 600))
    m = res.metrics
    assert m["diverged_at"] is not None and m["diverged_at"] < 500
    assert m["settling_steps"] is None and m["energy"] == float("inf")
    assert len(res.trajectory) == m["diverged_at"]


def test_prepared_simulation_runs_once_and_matches_simulate():
    sim = prepare_simulation(
        "henon", efuzzy.make("learner", "ss-fbem", rho=0.3), PerRuleLQR(), steps=520,
        control=(500, 520), bands=BANDS)
    first = sim.run()
    again = run(steps=520, control=(500, 520))
    assert first.trajectory.equals(again.trajectory)
    with pytest.raises(ValidationError, match="runs once"):
        sim.run()


def test_a_bad_argument_leaves_an_existing_history_file_in_place(tmp_path):
    old = tmp_path / "run.csv"
    old.write_text("k,x1\n0,1.0\n")
    with pytest.raises(ValidationError, match="x0"):
        efuzzy.simulate("henon", "ss-fbem", x0=[1.0, 2.0, 3.0], history=old)
    assert old.read_text() == "k,x1\n0,1.0\n"
    res = run(steps=30, control=None, history=old)
    assert len(res.trajectory) == 30 and len(pd.read_csv(old)) == 30


class _FailingPlant(Henon):
    def step(self, k, x, u):
        if k == 5:
            raise RuntimeError("actuator bus down")
        return super().step(k, x, u)


def test_a_failing_plant_update_leaves_the_loop_and_its_log_at_the_step():
    loop = ClosedLoop(_FailingPlant(), efuzzy.make("learner", "ss-fbem", rho=0.3),
                             control=None)
    for _ in range(5):
        loop.step()
    with pytest.raises(RuntimeError, match="actuator bus down"):
        loop.step()
    assert loop.k == 5 and len(loop.log) == 5 and list(loop.log["k"]) == list(range(5))
