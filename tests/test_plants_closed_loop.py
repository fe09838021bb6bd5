"""The evolving loop on the plants of ``studies/plants.toml``, learned only from data."""

import numpy as np
import pytest

import efuzzy

HENON_FIXED_POINT = np.array([0.63135448, 0.18940634])
FAULT = {"constant": [[550, 1.0], [550, 0.85]], "input_gain": [[550, 1.0], [550, 0.6]]}


def learner(**params):
    params = {"rho": 0.3, "rls_update": "active", **params}
    return efuzzy.make("learner", "ss-fbem", **params)


def states(res, n):
    return res.trajectory[[f"x{j + 1}" for j in range(n)]].to_numpy()


def held(res, n, setpoint, bands, start, stop):
    """Whether |x - x*| <= bands at every step of [start, stop)."""
    return bool(np.all(np.abs(states(res, n)[start:stop] - setpoint) <= bands))


def two_percent(res, n, setpoint, k_on):
    """The paper's rule: 2 % of the largest |x_j - x*_j| before k_on."""
    return 0.02 * np.abs(states(res, n)[:k_on] - setpoint).max(axis=0)


@pytest.mark.parametrize("name,limit", [("lozi", 10), ("henon-3d", 25)])
def test_new_map_settles_at_its_fixed_point(name, limit):
    plant = efuzzy.make("plant", name)
    x_star = plant.equilibrium
    res = efuzzy.simulate(plant, learner(), "fuzzy-lyapunov", steps=600, control=(500, 600),
                          setpoint=x_star)
    ts = res.metrics["settling_steps"]
    assert ts is not None and ts <= limit, res.metrics
    bands = two_percent(res, plant.n_states, x_star, 500)
    assert held(res, plant.n_states, x_star, bands, 500 + ts, 600)
    assert res.metrics["certified_fraction"] == 1.0


def test_henon_settles_at_its_fixed_point_in_shifted_learner_coordinates():
    model = learner()
    res = efuzzy.simulate("henon", model, "fuzzy-lyapunov", steps=650, control=(520, 620),
                          setpoint=HENON_FIXED_POINT)
    ts = res.metrics["settling_steps"]
    assert ts is not None and ts <= 10
    assert np.linalg.norm(states(res, 2)[619] - HENON_FIXED_POINT) < 5e-3
    # the learner works in e = x - x*: its model maps e = 0, u = 0 to about e = 0 (u* = 0)
    assert np.linalg.norm(model.predict_one(np.zeros(2), np.zeros(1))) < 5e-3
    # after the window the orbit leaves the unstable fixed point again
    assert np.abs(states(res, 2)[640:] - HENON_FIXED_POINT).max() > 0.1


@pytest.mark.parametrize("window,steps", [((500, 600), 600), ((250, 450), 450)])
def test_alpha_drift_while_learning_settles(window, steps):
    plant = efuzzy.make("plant", "henon-tv", alpha=[[200, 1.4], [400, 1.2]])
    res = efuzzy.simulate(plant, learner(), "fuzzy-lyapunov", steps=steps, control=window)
    ts = res.metrics["settling_steps"]
    assert ts is not None and ts <= 10, res.metrics


@pytest.fixture(scope="module")
def fault_runs():
    """The actuator fault with forgetting alone: change detection off, B known (the default
    learner's recovery is in tests/test_change.py)."""
    out = {}
    for forgetting in (1.0, 0.9):
        plant = efuzzy.make("plant", "henon-tv", **FAULT)
        out[forgetting] = efuzzy.simulate(
            plant, learner(forgetting=forgetting, change_detection="off"), "fuzzy-lyapunov",
            steps=700, control=(500, 700))
    return out


def test_actuator_fault_with_forgetting_reenters_band_within_100_steps(fault_runs):
    res = fault_runs[0.9]
    bands = np.array([0.0256, 0.0077])  # 2 % of the uncontrolled range (what bands=None gives)
    assert np.allclose(two_percent(res, 2, 0.0, 500), bands, atol=1e-4)
    assert held(res, 2, 0.0, bands, 520, 550)  # settled before the fault
    assert not held(res, 2, 0.0, bands, 550, 560)  # the fault throws it out
    assert held(res, 2, 0.0, bands, 650, 700)  # back within 100 steps, held to the end
    assert res.metrics["settling_steps"] <= 150


def test_actuator_fault_without_forgetting_stalls_off_target(fault_runs):
    res = fault_runs[1.0]
    assert res.metrics["settling_steps"] is None
    x = states(res, 2)[650:700]
    # a small orbit off the origin (a period-2 cycle), neither settled nor back on the attractor
    assert np.all(np.linalg.norm(x, axis=1) > 0.01)
    assert np.abs(x).max() < 0.3


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_measurement_noise_keeps_the_henon_loop_in_a_5_percent_band(seed):
    bands = 2.5 * np.array([0.0256, 0.0077])
    res = efuzzy.simulate("henon", learner(), "fuzzy-lyapunov", steps=600, control=(500, 600),
                          measurement_noise=0.001, seed=seed, bands=bands)
    ts = res.metrics["settling_steps"]
    assert ts is not None and ts <= 15
    assert held(res, 2, 0.0, bands, 500 + ts, 600)


def test_lorenz_is_held_at_c_plus():
    plant = efuzzy.make("plant", "lorenz", dt=0.05)
    x_star = plant.equilibrium
    box = np.array([[-20.0, 20.0], [-27.0, 27.0], [0.0, 50.0]]) - x_star[:, None]
    model = learner(rho=0.2, input_matrix=[[0.05], [0.0], [0.0]], coordinates="minmax",
                    bounds=box)
    res = efuzzy.simulate(plant, model, efuzzy.make("designer", "fuzzy-lyapunov", zeta=300.0),
                          steps=1400, control=(1200, 1400), setpoint=x_star)
    ts = res.metrics["settling_steps"]
    assert ts is not None and ts <= 120, res.metrics
    assert np.linalg.norm(states(res, 3)[1399] - x_star) < 0.1
