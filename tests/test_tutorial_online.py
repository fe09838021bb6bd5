"""The online tutorial's loop (examples/online_pendulum.py) runs, without sleeping.

``realtime=False`` takes the tutorial's code path minus the sleep to the period; the tests
never sleep and assert nothing about time, only what the loop does with the controller.
"""

from __future__ import annotations

import importlib.util
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import efuzzy

pytest.importorskip("gymnasium")

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def tutorial():
    spec = importlib.util.spec_from_file_location(
        "online_pendulum", ROOT / "examples" / "online_pendulum.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def no_sleep(monkeypatch):
    def refuse(seconds):
        raise AssertionError(f"the loop slept {seconds} s with realtime=False")

    monkeypatch.setattr(time, "sleep", refuse)


def test_the_tutorial_page_includes_the_script():
    page = (ROOT / "docs" / "tutorials" / "online-gymnasium.md").read_text()
    assert '--8<-- "examples/online_pendulum.py"' in page


def test_the_observation_map_gives_the_angle_from_upright(tutorial):
    x = tutorial.observation_to_state(np.array([np.cos(-2.5), np.sin(-2.5), 1.5], np.float32))
    np.testing.assert_allclose(x, [-2.5, 1.5], rtol=1e-6)


def test_the_loop_learns_then_catches_the_pendulum_as_simulate_does(tutorial, no_sleep):
    """Without a deadline the user's ``env.step`` loop is the study's base run through the
    gymnasium adapter and ``simulate``, step for step: one loop, two drivers."""
    res = tutorial.run(steps=700, learn_steps=500, deadline=None, realtime=False)
    log = res["log"]
    assert res["steps"] == 700 and res["control_steps"] == 200
    assert (log.loc[log["k"] < 500, "u1"] == 0).all()  # control=False: zeros, learning only
    assert (log.loc[log["k"] < 500, "design"] == "off").all()
    assert res["settling_steps"] is not None and res["settling_steps"] <= 80
    assert res["max_abs_u"] <= 2.0 and res["saturated_steps"] == 0
    assert res["deadline_misses"] == 0 == int(log["deadline_missed"].sum())
    assert res["overruns"] == 0 and len(res["latency"]) == 700
    assert "deadline misses: 0" in tutorial.report(res)

    plant = efuzzy.make("plant", "gymnasium", env="Pendulum-v1", state_map="pendulum-angle",
                        x0=(0.3, 0.0))
    sim = efuzzy.simulate(plant, tutorial.make_learner(), "fuzzy-lyapunov", steps=700,
                          control=(500, 700), fallback="withhold")
    columns = ["x1", "x2", "u1", "design"]
    pd.testing.assert_frame_equal(log[columns], sim.trajectory[columns])


def test_a_deadline_no_design_meets_applies_no_gain_and_counts_every_miss(tutorial, no_sleep):
    res = tutorial.run(steps=520, learn_steps=500, deadline=1e-9, realtime=False)
    window = res["log"].iloc[500:]
    assert window["deadline_missed"].all() and res["deadline_misses"] == 20
    assert (window["u1"] == 0).all()  # withheld: no rule has a certified gain
