"""python-control systems as plants: NonlinearIOSystem with dt=True and discrete StateSpace."""

from __future__ import annotations

import control
import numpy as np
import pytest

from efuzzy.errors import ValidationError
from efuzzy.learners.ssfbem import SSFBeM
from efuzzy.plants.adapters import IOSystemPlant, as_plant
from efuzzy.plants.henon import Henon
from efuzzy.prediction import predict_stream
from efuzzy.testing.checks_plant import plant_checks


def henon_update(t, x, u, params):
    """Eq. (hen2) in python-control's update-function convention."""
    alpha = params.get("alpha", 1.4) if params else 1.4
    return np.array([x[1] + 1.0 - alpha * x[0] * x[0] + u[0], 0.3 * x[0]])


def henon_system():
    return control.nlsys(henon_update, None, states=2, inputs=1, outputs=2, dt=True,
                         name="henon")


def linear_system():
    return control.ss([[0.5, 0.1], [0.0, 0.8]], [[1.0], [0.5]], np.eye(2), 0, dt=True)


def test_nonlinear_iosystem_steps_like_the_henon_plant():
    plant = as_plant(henon_system(), x0=[1.0, 0.0])
    assert isinstance(plant, IOSystemPlant)
    assert (plant.n_states, plant.n_inputs) == (2, 1)
    reference = Henon()
    x = y = plant.x0
    for k in range(30):
        u = np.array([0.01 * np.sin(k)])
        x, y = plant.step(k, x, u), reference.step(k, y, u)
        np.testing.assert_array_equal(x, y)


def test_parameters_reach_the_update_function():
    plant = IOSystemPlant(henon_system(), x0=[1.0, 0.0], params={"alpha": 1.2})
    np.testing.assert_allclose(plant.step(0, plant.x0, np.zeros(1)), [-0.2, 0.3])


def test_discrete_state_space_is_a_linear_plant():
    plant = as_plant(linear_system())
    assert plant.x0.tolist() == [0.0, 0.0]  # python-control systems carry no x0
    x, u = np.array([1.0, -1.0]), np.array([0.5])
    np.testing.assert_allclose(plant.step(0, x, u), [0.5 - 0.1 + 0.5, -0.8 + 0.25])


def test_a_control_system_is_usable_wherever_a_plant_is_expected():
    res = predict_stream(henon_system(), SSFBeM(rho=0.3), steps=60, x0=[1.0, 0.0])
    ref = predict_stream("henon", SSFBeM(rho=0.3), steps=60)
    assert res.metrics == ref.metrics


@pytest.mark.parametrize("system", [henon_system(), linear_system()], ids=["nlsys", "ss"])
def test_adapted_systems_pass_the_plant_conformance_checks(system):
    for name, check in plant_checks(IOSystemPlant(system, x0=[0.1, 0.0])):
        if name != "check_pickle":
            check()


def test_an_adapted_nonlinear_system_with_a_module_level_update_pickles():
    checks = dict(plant_checks(IOSystemPlant(henon_system(), x0=[0.1, 0.0])))
    checks["check_pickle"]()


def test_an_adapted_state_space_pickles():
    # python-control 0.10.2's StateSpace holds a lambda; IOSystemPlant pickles its matrices
    checks = dict(plant_checks(IOSystemPlant(linear_system(), x0=[0.1, 0.0])))
    checks["check_pickle"]()


def test_continuous_or_foreign_systems_are_rejected():
    with pytest.raises(ValidationError, match="discrete-time"):
        IOSystemPlant(control.ss([[-1.0]], [[1.0]], [[1.0]], 0))
    with pytest.raises(ValidationError, match="NonlinearIOSystem or control.StateSpace"):
        IOSystemPlant(object())
    with pytest.raises(ValidationError, match="x0"):
        IOSystemPlant(linear_system(), x0=[1.0, 2.0, 3.0])
