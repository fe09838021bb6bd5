"""The frozen policy: the saved certified PDC law, reproduced to 1e-12 without learning or
design, with numpy as its only import."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import efuzzy
from efuzzy import OnlineController
from efuzzy.errors import StateError, ValidationError
from efuzzy.plants import Henon
from efuzzy.reference import Sinusoid

LAWS = {
    "box granules, bounded LMI design, clip": (
        ("ss-fbem", {"rho": 0.3, "rls_update": "active"}), "fuzzy-lyapunov",
        {"input_limits": [(-0.4, 0.4)], "fallback": "relax"}),
    "box granules, keep, setpoint, zero outside": (
        ("ss-fbem", {"rho": 0.2}), "fuzzy-lyapunov",
        {"fallback": "keep", "setpoint": [0.63135, 0.18941], "unexplored": "zero"}),
    "gaussian clusters": (("ets", {"radius": 0.4}), "common-p", {}),
    "one global rule": (("rls-affine", {}), "lqr", {"input_limits": [(-1.0, 1.0)]}),
    "tracking, feedforward": (
        ("ss-fbem", {"rho": 0.3}), "fuzzy-lyapunov",
        {"reference": Sinusoid([0.2, 0.06], [0.1, 0.03], 40.0, [0.0, 1.0])}),
    "tracking, shift": (
        ("ss-fbem", {"rho": 0.3}), "fuzzy-lyapunov",
        {"reference": Sinusoid([0.2, 0.06], [0.1, 0.03], 40.0, [0.0, 1.0]),
         "tracking": "shift"}),
}


def _saved(law: str, path) -> OnlineController:
    (learner, params), designer, options = LAWS[law]
    ctl = OnlineController(efuzzy.make("learner", learner, **params), designer, **options)
    plant, x = Henon(), Henon().x0
    for k in range(540):
        x = plant.step(k, x, ctl.step(x, control=k >= 500))
    ctl.save(path)
    return ctl


def _states(ctl: OnlineController) -> np.ndarray:
    """Every state of the run, and random states around and beyond the attractor."""
    visited = ctl.log[["x1", "x2"]].to_numpy()
    wide = np.random.default_rng(3).uniform(-2.0, 2.0, (300, 2))
    return np.vstack([visited, wide])


@pytest.mark.parametrize("law", list(LAWS))
def test_the_frozen_policy_reproduces_the_saved_law_to_1e_12(law, tmp_path):
    states = _states(_saved(law, tmp_path / "s"))
    policy = efuzzy.load_policy(tmp_path / "s")
    frozen = OnlineController.load(tmp_path / "s", history=False)  # learning frozen: no step
    rb, controller = frozen.learner.rule_base(), frozen.controller
    assert policy.certified.sum() == sum(controller.gains(i) is not None
                                         for i in range(rb.n_rules)) > 0
    worst = 0.0
    for k, y in enumerate(states, start=540):
        e = y - frozen.origin(k)
        u, _ = controller.control(rb, e, frozen._target(k))
        if frozen.input_limits is not None:
            u = np.clip(u, frozen.input_limits[:, 0], frozen.input_limits[:, 1])
        got = policy(y, k)
        assert got.shape == (1,)
        worst = max(worst, float(np.abs(got - u).max()))
    assert worst <= 1e-12


def test_the_policy_keeps_every_rules_certificate(tmp_path):
    ctl = _saved("box granules, bounded LMI design, clip", tmp_path / "s")
    policy = efuzzy.load_policy(tmp_path / "s")
    for i in range(ctl.learner.n_rules):
        certificate = ctl.controller.certificate(i)
        assert policy.certified[i] == (certificate is not None)
        if certificate is not None:
            assert policy.margins[i] == certificate[1] >= 0.0
            np.testing.assert_array_equal(policy.K[i], ctl.controller.gains(i)[0])
    y = np.array([0.3, 0.1])
    assert np.all(np.abs(policy(y)) <= 0.4)
    assert "certified gains" in repr(policy)


def test_the_policy_imports_numpy_only(tmp_path):
    _saved("box granules, bounded LMI design, clip", tmp_path / "s")
    code = f"""
import sys
import efuzzy
policy = efuzzy.load_policy({str(tmp_path / 's')!r})
u = policy([0.1, 0.05])
heavy = ("cvxpy", "clarabel", "scs", "scipy", "pandas", "pyarrow", "matplotlib", "control",
         "threadpoolctl", "dask", "gymnasium", "pysindy")
print(sorted(m for m in sys.modules if m.split(".")[0] in heavy))
print(u.tolist())
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    loaded, u = out.stdout.splitlines()
    assert loaded == "[]"
    assert np.array_equal(np.array(eval(u)), efuzzy.load_policy(tmp_path / "s")([0.1, 0.05]))


def test_a_state_without_certified_gains_has_no_policy(tmp_path):
    ctl = OnlineController("ss-fbem", None)
    plant, x = Henon(), Henon().x0
    for k in range(50):
        x = plant.step(k, x, ctl.step(x, control=False))
    ctl.save(tmp_path / "s")
    with pytest.raises(StateError, match="no certified gains.*no law to apply"):
        efuzzy.load_policy(tmp_path / "s")


@pytest.mark.parametrize("y, k, match", [
    ([0.1], None, r"shape \(2,\)"),
    ([0.1, np.nan], None, "finite"),
    ("ab", None, "real vector"),
    ([0.1, 0.0], None, r"policy\(y, k\)"),
    ([0.1, 0.0], -1, r"k >= 0"),
])
def test_the_policy_refuses_a_bad_measurement(y, k, match, tmp_path):
    _saved("tracking, shift", tmp_path / "s")
    policy = efuzzy.load_policy(tmp_path / "s")
    with pytest.raises(ValidationError, match=match):
        policy(y, k) if k is not None else policy(y)
