"""The peer adapters of ``benchmarks/peers.py`` run the Table 1 protocol on a short stream.

River and pysindy are optional: their tests are skipped when the library is missing. The
evolvingfuzzysystems worker is exercised with a stand-in model (the library itself runs only
in its own environment, built by the benchmark).
"""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import efuzzy
from efuzzy.prediction import predict_stream

ROOT = Path(__file__).resolve().parents[1]
K_F = 40


@pytest.fixture(scope="module")
def peers():
    sys.path.insert(0, str(ROOT))
    try:
        yield importlib.import_module("benchmarks.peers")
    finally:
        sys.path.remove(str(ROOT))


@pytest.fixture(scope="module")
def henon(peers):
    return peers.Stream.of(peers.MAPS[0], K_F)


def test_stream_is_the_uncontrolled_orbit(peers, henon):
    plant = efuzzy.make("plant", "henon")
    assert henon.states.shape == (K_F + 2, 2)
    np.testing.assert_array_equal(henon.states[0], plant.x0)
    np.testing.assert_array_equal(henon.states[7], plant.step(6, henon.states[6], np.zeros(1)))


def test_one_step_is_predict_streams_protocol(peers, henon):
    peer = peers.efuzzy_peer("ss-fbem", henon)
    error, steps = peers.one_step(peer, henon.states, K_F)
    reference = predict_stream("henon", efuzzy.make("learner", "ss-fbem", rho=peers.RHO), K_F,
                               history=True)
    assert error == reference.metrics["rmse"]
    xhat = reference.trajectory[["xhat1", "xhat2"]].to_numpy()[1:]  # x~(k+1), k = 1..K_F
    np.testing.assert_array_equal(steps, np.linalg.norm(henon.states[2:] - xhat, axis=1))
    assert peer.rules() == str(reference.metrics["rules"])


class Persistence:
    """Predicts the last target it learned: x~(k+1) = x(k) when learning comes after."""

    def __init__(self):
        self.last = None

    def learn_one(self, x, x_next):
        self.last = x_next

    def predict_one(self, x):
        return self.last

    def rules(self):
        return ""


def test_one_step_predicts_before_learning(peers, henon):
    error, steps = peers.one_step(Persistence(), henon.states, K_F)
    x = henon.states
    expected = np.linalg.norm(x[2:] - x[1:-1], axis=1)
    np.testing.assert_allclose(steps, expected, rtol=0, atol=0)
    assert error == pytest.approx(expected.mean(), rel=1e-15)


@pytest.mark.parametrize("name", ["AMRules", "HoeffdingAdaptiveTreeRegressor", "KNNRegressor",
                                  "PolynomialExtender | LinearRegression"])
def test_river_adapters_run(peers, henon, name):
    pytest.importorskip("river")
    method = next(m for m in peers.methods(with_efs=False) if m.name == name)
    cell = peers.measure([method], henon, K_F, repeats=1, warmup=False)[name]
    assert not cell.failed
    assert cell.scored == K_F and np.isfinite(cell.error) and cell.error < 1.0
    assert len(cell.peer.models) == 2  # one model per state
    if name in ("AMRules", "HoeffdingAdaptiveTreeRegressor"):
        assert len(cell.rules.split("+")) == 2 and all(c.isdigit() for c in cell.rules.split("+"))
    else:
        assert cell.rules == ""


def test_measure_times_every_repetition_and_reports_a_failing_method(peers, henon):
    def broken(stream):
        raise ValueError("no model")

    chosen = [peers.Method("test", "persistence", "", lambda s: Persistence()),
              peers.Method("test", "broken", "", broken)]
    cells = peers.measure(chosen, henon, K_F, repeats=3, warmup=True)
    x = henon.states
    assert cells["persistence"].error == pytest.approx(
        np.linalg.norm(x[2:] - x[1:-1], axis=1).mean(), rel=1e-15)
    assert cells["persistence"].spread == 0 and cells["persistence"].us > 0
    assert cells["broken"].failed == "failed: ValueError: no model"


def test_every_efuzzy_learner_gets_its_settings_per_map(peers):
    lorenz = peers.Stream.of(next(m for m in peers.MAPS if m.plant == "lorenz"), K_F)
    henon = peers.Stream.of(peers.MAPS[0], K_F)
    for name in ("ss-fbem", "ets"):  # the learners with coordinates: min-max on Lorenz only
        params = peers.efuzzy_params(name, lorenz)
        assert params["coordinates"] == "minmax"
        np.testing.assert_array_equal(params["bounds"], lorenz.bounds)
        assert "coordinates" not in peers.efuzzy_params(name, henon)
    assert peers.efuzzy_params("ss-fbem", henon) == {"rho": peers.RHO}
    assert peers.efuzzy_params("sindy", lorenz) == {"threshold": peers.SINDY_THRESHOLD}
    assert peers.efuzzy_params("sindy", henon) == {} == peers.efuzzy_params("rls-affine", henon)
    assert peers.efuzzy_params("rls-affine, forgetting 0.9", henon) == {"forgetting": 0.9}
    assert isinstance(peers.efuzzy_params("oracle", henon)["plant"], efuzzy.Plant)
    rows = [m for m in peers.methods(with_efs=False) if m.family == "efuzzy"]
    names = [m.name for m in rows]
    assert names[0] == "ss-fbem" and names[-1] == "oracle"
    assert {"rls-affine", "ets", "sindy", "rls-affine, forgetting 0.9"} <= set(names)
    assert [m.note for m in rows if m.note] == [peers.ORACLE_NOTE]  # only the oracle
    assert "ORACLE" in rows[-1].label and "ORACLE" in rows[-1].settings


def test_efuzzy_rows_follow_predict_stream_and_the_oracle_is_exact(peers, henon):
    chosen = [m for m in peers.methods(with_efs=False) if m.family == "efuzzy"
              and m.name in ("rls-affine, forgetting 0.9", "oracle")]
    cells = peers.measure(chosen, henon, K_F, repeats=1, warmup=False)
    reference = predict_stream("henon", efuzzy.make("learner", "rls-affine", forgetting=0.9),
                               K_F, history=False)
    assert cells["rls-affine, forgetting 0.9"].error == reference.metrics["rmse"]
    assert cells["oracle"].error < 1e-12  # its linearisation at x(k) is the map at x(k)


def test_sindy_is_exact_on_henon_and_not_on_ikeda(peers, henon):
    pytest.importorskip("pysindy")
    peer = peers.SindyPeer(period=8)  # refits after each of the first 8 samples, then every 8
    _, steps = peers.one_step(peer, henon.states, K_F)
    assert max(steps[8:]) < 1e-12  # the map is in the degree-2 library
    truth = peers.true_polynomial(henon)
    found = peer.coefficients()
    for term, values in truth.items():
        np.testing.assert_allclose(found[term], values, atol=1e-12)
    ikeda = peers.Stream.of(peers.MAPS[-1], K_F)
    _, steps = peers.one_step(peers.SindyPeer(period=8), ikeda.states, K_F)
    assert np.mean(steps[8:]) > 1e-3  # no polynomial holds the Ikeda map


def test_report_lists_every_method_and_why_efs_did_not_run(peers, monkeypatch):
    def no_env(cache):
        raise peers.Unavailable("pip could not install numpy<2")

    monkeypatch.setattr(peers, "efs_python", no_env)
    monkeypatch.setattr(peers, "RHOS", (0.1,))
    monkeypatch.setattr(peers, "RIVER_PEERS", {})
    monkeypatch.setattr(peers, "sindy_peer", lambda s, threshold=None: Persistence())
    report = peers.run([peers.MAPS[0]], K_F, 1, True, Path("unused"))
    text = report.markdown()
    learners = [i.name for i in efuzzy.list_plugins("learner") if i.loaded]
    for name in learners:
        assert f"efuzzy `{name}`" in text
    assert f"efuzzy `oracle` {peers.ORACLE_NOTE} |" in text
    assert "evolvingfuzzysystems: not runnable here: pip could not install numpy<2" in text
    assert "evolvingfuzzysystems `eMG` |" not in text  # no rows for a section that did not run
    assert text.startswith("# One-step prediction") and "Generated by `python -m " in text
    assert "Machine load (1-minute load average)" in text
    error_table = text.split("### Error")[1].split("###")[0]
    ssfbem = predict_stream("henon", efuzzy.make("learner", "ss-fbem", rho=peers.RHO), K_F,
                            history=False).metrics["rmse"]
    assert f"| efuzzy `ss-fbem` | {ssfbem:.3g} |" in error_table
    steps = report.cells[("ss-fbem", "Henon")].steps
    second_half = text.split("### Error over the second half")[1].split("###")[0]
    assert f"| efuzzy `ss-fbem` | {np.mean(steps[K_F // 2:]):.3g} |" in second_half
    ratios = text.split("### Time per sample relative to ss-fbem")[1].split("###")[0]
    assert "| efuzzy `ss-fbem` | 1 |" in ratios
    ets = report.cells[("ets", "Henon")].us / report.cells[("ss-fbem", "Henon")].us
    assert f"| efuzzy `ets` | {ets:.2g} |" in ratios


def test_efs_worker_protocol_with_a_stand_in_model(peers, henon):
    worker = importlib.import_module("benchmarks.peers_efs")

    class LastTarget:
        """fit/evolve/predict/n_rules of the library's models; predicts its last target."""

        def fit(self, X, y):
            self.y = float(y[-1])

        evolve = fit

        def predict(self, X):
            return np.array([self.y])

        def n_rules(self):
            return 1

    bounds = henon.bounds.T
    error, rules, steps = worker.one_step(LastTarget, henon.states, bounds, K_F)
    x = henon.states
    expected = np.linalg.norm(x[2:] - x[1:-1], axis=1)  # a priori: x~(k+1) = x(k)
    np.testing.assert_allclose(steps, expected, rtol=1e-12, atol=1e-15)
    assert error == pytest.approx(expected.mean(), rel=1e-12)
    assert rules == [1, 1]


STAND_IN_EFS = """
import json, sys, types
for name in ("efuzzy", "threadpoolctl", "benchmarks"):  # none of them in the efs environment
    sys.modules[name] = None
sys.path.insert(0, sys.argv[1])
import numpy as np

class LastTarget:
    def fit(self, X, y):
        self.y = float(y[-1])
    evolve = fit
    def predict(self, X):
        return np.array([self.y])
    def n_rules(self):
        return 1

efs = types.ModuleType("evolvingfuzzysystems.eFS")
for name in ("ePL_KRLS_DISCO", "eMG", "exTS"):
    setattr(efs, name, LastTarget)
package = types.ModuleType("evolvingfuzzysystems")
package.eFS = efs
sys.modules.update({"evolvingfuzzysystems": package, "evolvingfuzzysystems.eFS": efs})
from importlib import metadata
metadata.version = lambda name: "stand-in"
import peers_efs
out = peers_efs.run_job(json.loads(sys.stdin.read()))
assert peers_efs.load_harness().__file__.endswith("harness.py")
print(json.dumps(out))
"""


def test_efs_worker_times_through_the_harness_without_efuzzy(henon):
    """The worker, run as a script where neither efuzzy nor threadpoolctl nor the benchmarks
    package can be imported, loads the harness by path and times every method with it."""
    job = {"k_f": K_F, "repeats": 2, "warmup": True, "streams": {"Henon": {
        "states": henon.states.tolist(), "bounds": henon.bounds.T.tolist()}}}
    run = subprocess.run([sys.executable, "-c", STAND_IN_EFS, str(ROOT / "benchmarks")],
                         input=json.dumps(job), capture_output=True, text=True, check=True)
    out = json.loads(run.stdout)
    x = henon.states
    expected = np.linalg.norm(x[2:] - x[1:-1], axis=1).mean()
    assert [r["method"] for r in out["results"]] == ["ePL-KRLS-DISCO", "eMG", "exTS"]
    for r in out["results"]:
        assert len(r["seconds"]) == 2 and all(t > 0 for t in r["seconds"])
        assert r["warmup_seconds"] > 0
        assert r["errors"] == pytest.approx([expected] * 2, rel=1e-12)
        assert r["rules"] == [1, 1]


def test_the_harness_imports_only_the_standard_library():
    code = ("import importlib.util, sys\n"
            "for name in ('numpy', 'threadpoolctl', 'efuzzy'):\n"
            "    sys.modules[name] = None\n"
            "spec = importlib.util.spec_from_file_location('h', sys.argv[1])\n"
            "h = importlib.util.module_from_spec(spec)\n"
            "sys.modules['h'] = h\n"
            "spec.loader.exec_module(h)\n"
            "t = h.interleaved({'a': [lambda: 1] * 3, 'b': [lambda: 2] * 3})\n"
            "print(t['a'].n, t['b'].results, t['a'].median <= t['a'].p95)\n")
    run = subprocess.run([sys.executable, "-c", code, str(ROOT / "benchmarks" / "harness.py")],
                         capture_output=True, text=True, check=True)
    assert run.stdout.split() == ["3", "[2,", "2,", "2]", "True"]
