"""The paper's headline on the real stack: learn, design online, stabilise Henon, let go."""

import numpy as np
import pytest

import efuzzy

BANDS = np.array([0.0256, 0.0077])


@pytest.fixture(scope="module")
def default_run():
    return efuzzy.simulate("henon", "ss-fbem", "fuzzy-lyapunov", steps=700, control=(500, 600),
                           bands=BANDS)


def test_default_configuration_settles_and_stays_in_band(default_run):
    m = default_run.metrics
    assert m["settling_steps"] is not None and m["settling_steps"] <= 20
    x = default_run.trajectory[["x1", "x2"]].to_numpy()
    assert np.all(np.abs(x[500 + m["settling_steps"] : 600]) <= BANDS)
    assert m["certified_fraction"] > 0.9


def test_chaos_returns_after_the_window(default_run):
    x = default_run.trajectory[["x1", "x2"]].to_numpy()[600:]
    outside = np.any(np.abs(x) > BANDS, axis=1)
    assert outside[-50:].mean() > 0.5
    assert np.abs(x[:, 0]).max() > 0.5  # back on the attractor's scale


@pytest.mark.parametrize("rho,zeta", [(0.2, 1.1), (0.5, 1.5)])
def test_certified_input_bound_holds_at_every_design_state(rho, zeta):
    learner = efuzzy.make("learner", "ss-fbem", rho=rho, rls_update="active")
    res = efuzzy.simulate("henon", learner, efuzzy.make("designer", "fuzzy-lyapunov", zeta=zeta),
                          bands=BANDS)
    t = res.trajectory
    bounded = t[(t["design"] == "certified") & t["input_bound"]]
    assert len(bounded) > 50
    assert np.all(np.abs(bounded["u_lin1"].to_numpy()) <= zeta * (1 + 1e-6))


def test_paper_literal_augmented_design_never_releases_a_gain():
    # regression: a rounding-level "decrease" (1e-17) with spectral radius exactly 1 once
    # passed the gain check at k = 526 of this configuration
    learner = efuzzy.make("learner", "ss-fbem", rho=0.3, rls_update="active")
    designer = efuzzy.make("designer", "fuzzy-lyapunov", zeta=1.1, affine="augmented")
    res = efuzzy.simulate("henon", learner, designer, bands=BANDS)
    assert res.metrics["certified_fraction"] == 0.0
    assert (res.trajectory["u1"] == 0.0).all()
