"""The Henon map, eqs. (hen1)-(hen2)."""

from __future__ import annotations

import numpy as np
import pytest

import efuzzy
from efuzzy.errors import ValidationError
from efuzzy.plants.henon import Henon


def test_one_step_by_hand():
    plant = Henon()
    # eq. (hen1) from x(0) = [1, 0]: x1 = 0 + 1 - 1.4 = -0.4, x2 = 0.3
    np.testing.assert_allclose(plant.step(0, plant.x0, np.zeros(1)), [-0.4, 0.3], atol=1e-15)
    # eq. (hen2): the input adds to x1 only
    np.testing.assert_allclose(plant.step(0, np.array([0.5, -0.2]), np.array([0.25])),
                               [-0.2 + 1 - 1.4 * 0.25 + 0.25, 0.15], atol=1e-15)


def test_fixed_points_match_the_paper_and_are_fixed():
    plant = Henon()
    fp = plant.fixed_points()
    np.testing.assert_allclose(fp, [[0.6314, 0.1894], [-1.1314, -0.3394]], atol=1e-4)
    for p in fp:
        np.testing.assert_allclose(plant.step(0, p, np.zeros(1)), p, atol=1e-12)


def test_fixed_points_follow_alpha_and_beta():
    plant = Henon(alpha=1.2, beta=0.2)
    for p in plant.fixed_points():
        np.testing.assert_allclose(plant.step(0, p, np.zeros(1)), p, atol=1e-12)


def test_orbit_spans_the_range_given_in_the_paper():
    plant = Henon()
    x, xs = plant.x0, [plant.x0]
    for k in range(5000):
        x = plant.step(k, x, np.zeros(1))
        xs.append(x)
    xs = np.array(xs)
    # section 4.3: x1 in [-1.2836, 1.2727], x2 in [-0.3851, 0.3818]
    np.testing.assert_allclose(xs.min(axis=0), [-1.2836, -0.3851], atol=2e-3)
    np.testing.assert_allclose(xs.max(axis=0), [1.2727, 0.3818], atol=2e-3)


def test_defaults_and_registry():
    plant = efuzzy.make("plant", "henon")
    assert isinstance(plant, Henon)
    assert (plant.alpha, plant.beta, plant.x0.tolist()) == (1.4, 0.3, [1.0, 0.0])
    assert efuzzy.make("plant", "henon", x0=[0.2, 0.1]).x0.tolist() == [0.2, 0.1]


@pytest.mark.parametrize("kwargs, name", [
    ({"alpha": float("nan")}, "alpha"), ({"beta": "0.3"}, "beta"), ({"x0": [1.0]}, "x0"),
    ({"x0": [1.0, float("inf")]}, "x0"),
])
def test_bad_parameters_raise_naming_them(kwargs, name):
    with pytest.raises(ValidationError, match=name):
        Henon(**kwargs)


def test_the_origin_is_held_by_a_constant_input():
    plant = Henon()
    assert plant.equilibrium.tolist() == [0.0, 0.0]
    np.testing.assert_array_equal(plant.step(0, plant.equilibrium, np.array([-1.0])), [0, 0])
