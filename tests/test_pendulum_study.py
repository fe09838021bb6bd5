"""The Pendulum-v1 study: its file loads, and its key runs do what docs/real-systems.md says.

The action space's limits [-2, 2] reach the controller through the plant: the LMI designers
bound the total local input to them, the commanded input is clipped to them and clipped steps
are counted and never certified.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import efuzzy

pytest.importorskip("gymnasium")

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "studies" / "pendulum.toml"
PENDULUM_B = [[0.0075], [0.15]]


def pendulum_run(x0, fallback="withhold", **kw):
    """One run of the study's base configuration (designer defaults, limits from the plant)."""
    plant = efuzzy.make("plant", "gymnasium", env="Pendulum-v1", state_map="pendulum-angle",
                        x0=x0)
    learner = efuzzy.make(
        "learner", "ss-fbem", rho=0.2, input_matrix=PENDULUM_B, coordinates="minmax",
        bounds=[[-math.pi, math.pi], [-8.0, 8.0]], rls_update="active")
    kw.setdefault("steps", 700)
    kw.setdefault("control", (500, 700))
    res = efuzzy.simulate(plant, learner, "fuzzy-lyapunov", "clarabel-direct",
                          fallback=fallback, bands=[0.05, 0.1], **kw)
    return res, plant


def test_the_study_loads_and_every_table_selects_runs():
    study = efuzzy.load(STUDY)
    labels = {run.config["params"]["label"] for run in study.runs()}
    assert {"th0 = 0.3", "th0 = 0.5", "hold at rest at th* = 0.5"} <= labels
    assert all(run.config["plugins"]["plant"]["params"]["env"] == "Pendulum-v1"
               for run in study.runs())


def test_from_th0_0_3_it_is_caught_and_held_within_the_limits_without_a_zeta():
    """The study's base run: limits from the action space, no input bound given."""
    res, plant = pendulum_run((0.3, 0.0))
    m = res.metrics
    assert m["settling_steps"] is not None and m["settling_steps"] <= 80
    assert m["max_abs_u"] <= 2.0 and m["saturated_steps"] == 0
    assert plant.saturated_steps == 0  # the adapter never had to clip
    assert m["certified_fraction"] > 0.9


def test_holding_at_rest_beyond_asin_0_4_fails_cleanly():
    """At rest at th = 0.5 gravity needs |u| = 5 sin 0.5 > 2: no settling, |u| <= 2."""
    res, _ = pendulum_run((0.5, 0.0), setpoint=[0.5, 0.0])
    m = res.metrics
    assert m["settling_steps"] is None and m["diverged_at"] is None
    assert len(res.trajectory) == 700
    assert np.abs(res.trajectory["u1"]).max() <= 2.0


def test_the_relaxed_fallback_is_clipped_counted_and_not_certified():
    """Its unbounded gains ask for more than the limits: the clip keeps |u| <= 2, and the
    clipped steps count as saturated and never as certified."""
    res, plant = pendulum_run((0.5, 0.0), fallback="relax", setpoint=[0.5, 0.0])
    m, traj = res.metrics, res.trajectory
    assert m["max_abs_u_linear"] > 2.0 >= m["max_abs_u"]
    assert m["saturated_steps"] > 0 and plant.saturated_steps == 0
    window = traj.iloc[500:700]
    certified = window["design"].isin(["certified", "relaxed"]) & ~window["saturated"]
    attempted = window["design"].isin(["certified", "relaxed", "failed"])
    assert m["certified_fraction"] == certified.sum() / attempted.sum()
    assert m["certified_fraction"] < window["design"].isin(["certified", "relaxed"]).sum() / (
        attempted.sum())
