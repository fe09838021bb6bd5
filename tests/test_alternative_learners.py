"""rls-affine, ets, sindy and the plant oracle: their formulas, options and closed loops.

The conformance suite runs on every registered learner in ``test_conformance_base.py``; this
file checks what each one computes.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from _streams import henon

import efuzzy
from efuzzy.errors import ConfigError, ValidationError
from efuzzy.learners import ETS, PlantOracle, RLSAffine, SINDy, SSFBeM
from efuzzy.learners import sindy as sindy_module
from efuzzy.learners._rls import weighted_rls
from efuzzy.plant import Plant
from efuzzy.prediction import predict_stream

U0 = np.zeros(1)
NEW = ("rls-affine", "ets", "sindy", "oracle")
DESIGNERS = ("fuzzy-lyapunov", "feng-relaxed", "common-p", "lqr")


def henon_jacobian(x):
    """``(A, a0)`` of eq. (hen2) linearised at ``x`` with ``u = 0``."""
    A = np.array([[-2.8 * x[0], 1.0], [0.3, 0.0]])
    f = np.array([x[1] + 1.0 - 1.4 * x[0] ** 2, 0.3 * x[0]])
    return A, f - A @ x


def linear_stream(steps, rng, B=((1.0,), (0.0,))):
    """States, inputs and next states of ``x+ = a0 + A x + B u`` with random inputs."""
    A, a0, B = np.array([[0.5, 0.2], [-0.3, 0.8]]), np.array([0.1, -0.2]), np.array(B)
    x, u = rng.uniform(-1, 1, (steps, 2)), rng.standard_normal((steps, B.shape[1]))
    return x, u, a0 + x @ A.T + u @ B.T, (a0, A, B)


def make_learner(name, **params):
    if name == "oracle":
        params.setdefault("plant", "henon")
    return efuzzy.make("learner", name, **params)


# ------------------------------------------------------------------------ weighted RLS
def test_weighted_rls_is_weighted_least_squares_with_its_prior():
    rng = np.random.default_rng(0)
    p, n, steps = 3, 2, 40
    phi = np.column_stack([np.ones(steps), rng.standard_normal((steps, p - 1))])
    y, w = rng.standard_normal((steps, n)), rng.uniform(0.05, 1.0, steps)
    theta, P = np.zeros((1, p, n)), 10.0 * np.eye(p)[None]
    for k in range(steps):
        theta, P = weighted_rls(theta, P, np.full(1, 30.0), phi[k], y[k], w[k:k + 1], 1.0)
    info = np.eye(p) / 10.0 + (phi * w[:, None]).T @ phi
    np.testing.assert_allclose(theta[0], np.linalg.solve(info, (phi * w[:, None]).T @ y),
                               rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(P[0], np.linalg.inv(info), rtol=1e-9, atol=1e-12)


def test_weighted_rls_with_a_vanishing_weight_changes_nothing():
    theta, P = np.ones((1, 3, 2)), np.eye(3)[None]
    t2, P2 = weighted_rls(theta, P, np.full(1, 10.0), np.ones(3), np.zeros(2),
                          np.full(1, 1e-300), 0.9)
    np.testing.assert_allclose(t2, theta, rtol=1e-15)
    np.testing.assert_allclose(P2, P / 0.9, rtol=1e-15, atol=1e-290)  # trace 3 <= 0.9 * 10
    t3, P3 = weighted_rls(theta, P, np.full(1, 2.0), np.ones(3), np.zeros(2),
                          np.full(1, 1e-300), 0.9)
    np.testing.assert_allclose(P3, P, rtol=1e-15, atol=1e-290)  # guard: trace 3 > 0.9 * 2


# ------------------------------------------------------------------------- rls-affine
def test_rls_affine_identifies_a_linear_plant_with_known_input_matrix():
    x, u, y, (a0, A, B) = linear_stream(200, np.random.default_rng(1))
    learner = RLSAffine(forgetting=1.0, rls_covariance=1e6)
    for k in range(200):
        learner.learn_one(x[k], u[k], y[k])
    rb = learner.rule_base()
    assert rb.n_rules == 1 and rb.membership.family == "global" and rb.revision[0] == 200
    np.testing.assert_allclose(rb.A[0], A, atol=1e-6)
    np.testing.assert_allclose(rb.a0[0], a0, atol=1e-6)
    np.testing.assert_array_equal(rb.B[0], B)


def test_rls_affine_learns_a_two_input_matrix():
    B = ((1.0, 0.5), (0.0, 2.0))
    x, u, y, truth = linear_stream(200, np.random.default_rng(2), B)
    learner = RLSAffine(forgetting=1.0, rls_covariance=1e6, input_model="learned")
    for k in range(200):
        learner.learn_one(x[k], u[k], y[k])
    np.testing.assert_allclose(learner.rule_base().B[0], truth[2], atol=1e-6)


def test_rls_affine_forgetting_tracks_a_change():
    rng = np.random.default_rng(3)
    x, u, y, (a0, A, B) = linear_stream(400, rng)
    y[200:] += np.array([0.5, 0.0])  # the affine term jumps
    errors = {}
    for lam in (1.0, 0.9):
        learner = RLSAffine(forgetting=lam)
        for k in range(400):
            learner.learn_one(x[k], u[k], y[k])
        errors[lam] = abs(learner.rule_base().a0[0, 0] - (a0[0] + 0.5))
    assert errors[0.9] < 1e-6 < errors[1.0]


# ------------------------------------------------------------------------------- ets
def _direct_potential(point, samples):
    """``1 / (1 + mean ||point - z_l||^2)`` over ``samples`` (the potential of eTS)."""
    d2 = np.sum((samples - point) ** 2, axis=1)
    return 1.0 / (1.0 + d2.mean())


def test_ets_potentials_and_rule_decisions_follow_the_direct_formulas():
    x = henon(300)
    learner = ETS(radius=0.3)
    Z = np.hstack([x[:-1], x[1:]])
    origin = []  # index of the sample each focal point is
    for k in range(300):
        if k:
            own = [[j for j in range(k) if j != i] for i in origin]
            focal = [_direct_potential(Z[i], Z[[*o, k]]) for i, o in zip(origin, own,
                                                                        strict=True)]
            pz = _direct_potential(Z[k], Z[:k])
        created, replaced = learner.n_created, learner.n_replaced
        learner.learn_one(x[k], U0, x[k + 1])
        if k == 0:
            origin.append(0)
            continue
        best = max(focal)  # P(z(k)) > best creates or replaces (up to rounding: at k = 1 the
        # two potentials are both 1 / (1 + d^2))
        if learner.n_created > created:
            assert pz > best * (1 - 1e-12)
            origin.append(k)
        elif learner.n_replaced > replaced:
            assert pz > best * (1 - 1e-12)
            d = np.sqrt(np.sum((Z[origin] - Z[k]) ** 2, axis=1))
            assert pz / best - d.min() / 0.3 >= 1.0
            origin[int(d.argmin())] = k
        else:
            assert pz <= best * (1 + 1e-12)
        expected = [_direct_potential(Z[i], Z[[j for j in range(k + 1) if j != i]])
                    for i in origin]
        np.testing.assert_allclose(learner.potentials(), expected, rtol=1e-9)
    assert learner.n_rules == len(origin) >= 2


def test_ets_snapshot_is_gaussian_clusters_at_the_focal_states():
    x = henon(100)
    learner = ETS(radius=0.4)
    for k in range(100):
        learner.learn_one(x[k], U0, x[k + 1])
    rb = learner.rule_base()
    g = rb.membership
    assert g.family == "gaussian" and g.threshold == math.exp(-4.0)
    np.testing.assert_array_equal(g.radii, np.full((rb.n_rules, 2), 0.4))
    for c in g.centers:  # every focal point is a sample of the stream
        assert np.any(np.all(x[:-1] == c, axis=1))
    # a rule is active within radius r of its focal point, inactive beyond
    assert rb.active(g.centers[0] + [0.39, 0.0]).tolist().count(0) == 1
    assert 0 not in rb.active(g.centers[0] + [0.41, 0.0]).tolist()


def test_ets_one_step_error_on_the_table1_stream():
    """Measured: mean one-step error 0.096 with 4 rules (the default radius 0.3)."""
    result = predict_stream("henon", ETS(), 500, history=False)
    assert result.metrics["rules"] == 4 and 0.05 < result.metrics["rmse"] < 0.12


# ----------------------------------------------------------------------------- sindy
def test_sindy_identifies_the_henon_map_exactly():
    x = henon(60)
    learner = SINDy(period=20)
    for k in range(60):
        learner.learn_one(x[k], U0, x[k + 1])
    # library 1, x1, x2, x1^2, x1 x2, x2^2 (pysindy's order); x+ - B u = [1 + x2 - 1.4 x1^2,
    # 0.3 x1]
    np.testing.assert_allclose(learner.coefficients(),
                               [[1, 0, 1, -1.4, 0, 0], [0, 0.3, 0, 0, 0, 0]], atol=1e-10)
    rb = learner.rule_base()
    A, a0 = henon_jacobian(x[60])
    np.testing.assert_allclose(rb.A[0], A, atol=1e-10)
    np.testing.assert_allclose(rb.a0[0], a0, atol=1e-10)
    np.testing.assert_array_equal(rb.B[0], [[1.0], [0.0]])


def test_sindy_refits_first_when_the_library_is_determined_then_every_period():
    x = henon(80)
    learner = SINDy(window=30, period=25)
    fits = []
    for k in range(80):
        learner.learn_one(x[k], U0, x[k + 1])
        fits.append(learner.n_fits)
    # 6 library terms (degree 2 in 2 states): the first fit after 6 samples, then 31, 56
    assert fits[4] == 0 and fits[5] == 1 and fits[29] == 1 and fits[30] == 2
    assert fits[55] == 3 and fits[-1] == 3 and learner.fit_failures == 0
    assert learner.rule_base().n_rules == 1


def test_sindy_learned_input_matrix_from_an_excited_stream():
    rng = np.random.default_rng(4)
    x, u, y, (a0, A, B) = linear_stream(60, rng)
    learner = SINDy(degree=1, input_model="learned", threshold=0.01, period=10)
    for k in range(60):
        learner.learn_one(x[k], u[k], y[k])
    rb = learner.rule_base()
    np.testing.assert_allclose(rb.B[0], B, atol=1e-8)
    np.testing.assert_allclose(rb.A[0], A, atol=1e-8)


def test_sindy_without_pysindy_is_unavailable_with_a_reason(monkeypatch):
    monkeypatch.setattr(sindy_module, "_pysindy_problem",
                        lambda: "pysindy is not importable (ModuleNotFoundError: ...)")
    availability = SINDy.available()
    assert not availability and availability.usable is False
    assert "pysindy" in availability.reason
    with pytest.raises(ConfigError, match=r"pysindy.*efuzzy\[sindy\]"):
        SINDy()


def test_importing_the_learners_does_not_import_pysindy():
    import subprocess
    import sys

    code = "import sys, efuzzy.learners; print('pysindy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


# ---------------------------------------------------------------------------- oracle
def test_oracle_is_the_henon_linearisation_at_the_current_state():
    x = henon(20)
    oracle = PlantOracle("henon")
    assert oracle.rule_base().n_rules == 0 and oracle.predict_one(x[0], U0) is None
    for k in range(20):
        oracle.learn_one(x[k], U0, x[k + 1])
        A, a0 = henon_jacobian(x[k + 1])
        rb = oracle.rule_base()
        np.testing.assert_allclose(rb.A[0], A, atol=1e-9)
        np.testing.assert_allclose(rb.a0[0], a0, atol=1e-9)
        np.testing.assert_allclose(rb.B[0], [[1.0], [0.0]], atol=1e-9)
    assert predict_stream("henon", PlantOracle("henon"), 200).metrics["rmse"] < 1e-9


class MarkedJacobian(Plant):
    """A plant with its own (deliberately marked) Jacobian."""

    n_states, n_inputs = 2, 1

    def step(self, k, x, u):
        return np.array([x[1], 0.5 * x[0] + u[0]])

    def jacobian(self, k, x, u):
        return np.full((2, 2), 7.0), np.full((2, 1), 3.0)


def test_oracle_uses_the_plants_own_jacobian_and_its_time_index():
    oracle = PlantOracle(MarkedJacobian())
    oracle.learn_one([0.1, 0.2], U0, [0.2, 0.05])
    rb = oracle.rule_base()
    np.testing.assert_array_equal(rb.A[0], np.full((2, 2), 7.0))
    np.testing.assert_array_equal(rb.B[0], np.full((2, 1), 3.0))
    tv = efuzzy.make("plant", "henon-tv")
    oracle = PlantOracle(tv)
    x = np.array([0.3, 0.1])
    for _ in range(3):
        oracle.learn_one(x, U0, x)
    alpha = tv.parameters_at(3)["alpha"]  # the current state is x(3)
    assert oracle.rule_base().A[0][0, 0] == pytest.approx(-2 * alpha * x[0], rel=1e-8)


def test_oracle_needs_a_plant_and_says_it_is_an_oracle():
    with pytest.raises(ValidationError, match="plant must be given"):
        PlantOracle()
    with pytest.raises(ValidationError, match="plant_params"):
        PlantOracle(efuzzy.make("plant", "henon"), plant_params={"alpha": 1.2})
    assert "ORACLE" in PlantOracle.__doc__ and "oracle" in efuzzy.learners.__doc__.lower()
    info = {p.name: p for p in efuzzy.list_plugins("learner")}
    assert "oracle" in info["oracle"].target.lower()


# ----------------------------------------------------------------- several inputs
@pytest.mark.parametrize("name", ["ss-fbem", "rls-affine", "ets", "sindy"])
def test_two_inputs_without_an_input_matrix_are_refused_not_assumed_e1(name):
    learner = efuzzy.make("learner", name)
    for call in (lambda: learner.predict_one(np.zeros(2), np.zeros(2)),
                 lambda: learner.learn_one(np.zeros(2), np.zeros(2), np.zeros(2))):
        with pytest.raises(ValidationError, match="input_matrix.*input_model='learned'"):
            call()
    assert learner.n_rules == 0
    x, u, y, _ = linear_stream(30, np.random.default_rng(5), ((1.0, 0.5), (0.0, 2.0)))
    learned = efuzzy.make("learner", name, input_model="learned")
    for k in range(30):
        learned.learn_one(x[k], u[k], y[k])
    assert learned.rule_base().n_inputs == 2


def test_a_two_input_plant_is_refused_by_the_default_learner():
    plant = control.ss(np.array([[0.5, 0.2], [0.0, 1.2]]), np.eye(2), np.eye(2), 0, dt=True)
    with pytest.raises(ValidationError, match="input_matrix"):
        efuzzy.simulate(plant, "ss-fbem", "lqr", steps=60, control=(40, 60), x0=[0.3, 0.2])
    result = efuzzy.simulate(plant, SSFBeM(input_model="learned", input_matrix=np.eye(2)),
                             "lqr", steps=60, control=(40, 60), x0=[0.3, 0.2])
    assert np.abs(result.trajectory["u2"]).max() > 0.0, "the second input must act"


# ------------------------------------------------------------------------- rho bound
@pytest.mark.parametrize("rho", [5e-324, 1e-160])
def test_a_rho_too_small_for_the_local_prior_is_named(rho):
    with pytest.raises(ValidationError, match=r"rho = .* too small.*must exceed 7.46e-154"):
        SSFBeM(rho=rho)
    SSFBeM(rho=rho, rls_prior="isotropic").learn_one([1.0, 0.0], U0, [0.0, 0.3])
    learner = SSFBeM(rho=1e-150)
    learner.learn_one([1.0, 0.0], U0, [0.0, 0.3])  # just above the bound: a finite update
    assert np.isfinite(learner.covariances()).all()


def test_the_rho_bound_scales_with_the_granulation_coordinates():
    bounds = [[0.0, 1e-100], [0.0, 1.0]]
    with pytest.raises(ValidationError, match="rho = 1e-60"):
        SSFBeM(rho=1e-60, coordinates="minmax", bounds=bounds)


# --------------------------------------------------------------- every designer
@pytest.mark.parametrize("designer", DESIGNERS)
@pytest.mark.parametrize("name", NEW)
def test_every_learner_drives_every_designer_on_a_short_henon_loop(name, designer):
    params = {} if designer == "lqr" else {"zeta": 1.5}
    result = efuzzy.simulate("henon", make_learner(name), efuzzy.make("designer", designer,
                             **params), "clarabel-direct", steps=150, control=(120, 150))
    m, traj = result.metrics, result.trajectory
    assert m["diverged_at"] is None and m["designs"] > 0 and m["certified_fraction"] > 0
    assert np.abs(traj["u1"].iloc[120:150]).max() > 0.0
    assert (traj["u1"].iloc[:120] == 0.0).all() and m["rules"] >= 1
    if name in ("sindy", "oracle"):  # exact local models: the loop settles quickly
        assert m["settling_steps"] is not None and m["settling_steps"] <= 10


def test_efuzzy_plugins_lists_the_learners(capsys):
    from efuzzy.cli import main

    assert main(["plugins"]) == 0
    lines = [line.split() for line in capsys.readouterr().out.splitlines()]
    listed = {row[1] for row in lines if row and row[0] == "learner"}
    assert set(NEW) | {"ss-fbem"} <= listed
