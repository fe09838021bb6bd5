"""Learning from a recorded log (``efuzzy learn``): Table 1's protocol on a table, bad rows
by ``on_invalid``, and nothing written unless the whole log was learnt."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from _streams import henon

import efuzzy
from efuzzy import OnlineController
from efuzzy.cli import main
from efuzzy.errors import ValidationError
from efuzzy.plants import Henon
from efuzzy.prediction import predict_stream
from efuzzy.state import read_state


def _log(steps: int = 501) -> pd.DataFrame:
    x = henon(steps)
    return pd.DataFrame({"k": np.arange(steps + 1), "x1": x[:, 0], "x2": x[:, 1], "u1": 0.0})


@pytest.mark.parametrize("params", [{"rho": 0.3}, {"rho": 0.2, "rls_update": "active",
                                                   "estimate": "blend"}], ids=str)
def test_a_log_of_the_uncontrolled_plant_gives_table_1s_figures_bit_for_bit(params, tmp_path):
    reference = predict_stream("henon", efuzzy.make("learner", "ss-fbem", **params), 500,
                               history=False)
    _log().to_parquet(tmp_path / "log.parquet")
    result = efuzzy.learn_log(tmp_path / "log.parquet", "ss-fbem", params)
    assert result.metrics["rmse"] == reference.metrics["rmse"]
    assert result.metrics["rules"] == reference.metrics["rules"]
    assert result.rule_base.equals(reference.rule_base)
    assert (result.metrics["transitions"], result.metrics["predictions"]) == (501, 500)


def test_the_recorded_input_is_learnt():
    """A log of a forced plant: each transition is learnt with the input of its row."""
    plant, x, rows = Henon(), Henon().x0, []
    for k in range(300):
        u = np.array([0.01 * np.sin(0.7 * k)])
        rows.append((k, *x, *u))
        x = plant.step(k, x, u)
    log = pd.DataFrame(rows, columns=["k", "x1", "x2", "u1"])
    forced = efuzzy.learn_log(log, "ss-fbem", {"rho": 0.3, "input_model": "learned"})
    learner = efuzzy.make("learner", "ss-fbem", rho=0.3, input_model="learned")
    X, U = log[["x1", "x2"]].to_numpy(), log[["u1"]].to_numpy()
    for k in range(299):
        learner.learn_one(X[k], U[k], X[k + 1])
    assert forced.rule_base.equals(learner.rule_base())
    unforced = efuzzy.learn_log(log.assign(u1=0.0), "ss-fbem",
                                {"rho": 0.3, "input_model": "learned"})
    assert not np.array_equal(unforced.rule_base.B, forced.rule_base.B)


def test_learning_writes_metrics_figures_and_a_state_the_controller_starts_from(tmp_path):
    _log().to_csv(tmp_path / "log.csv", index=False)
    out = tmp_path / "out"
    result = efuzzy.learn_log(tmp_path / "log.csv", "ss-fbem", {"rho": 0.3}, out=out)
    assert sorted(p.name for p in out.iterdir()) == [
        "granules.csv", "granules.png", "metrics.json", "metrics.md", "rules.png", "state"]
    record = json.loads((out / "metrics.json").read_text())
    assert record["metrics"]["rules"] == 19 and record["learner"]["params"]["rho"] == 0.3
    manifest = read_state(out / "state")[0]
    assert record["state"]["sha256"] == manifest["integrity"]["sha256"]
    assert len(pd.read_csv(out / "granules.csv")) == 19
    assert "| rmse | 0.0238677 |" in (out / "metrics.md").read_text()
    ctl = OnlineController.load(out / "state", designer="lqr")
    assert ctl.k == 502 and ctl.learner.rule_base().equals(result.rule_base)
    plant, x = Henon(), Henon().x0
    for k in range(502, 540):  # the learnt model, now controlling
        x = plant.step(k, x, ctl.step(x))
    assert (ctl.log["design"] == "certified").any()
    assert np.abs(x).max() < 0.05


def _with(frame: pd.DataFrame, row: int, column: str, value) -> pd.DataFrame:
    kind = object if isinstance(value, str) else float
    frame = frame.astype({column: kind})
    frame.loc[row, column] = value
    return frame


#: damage -> (change, rows skipped, rows missing, transitions learnt (of 501), message)
BAD_LOGS = {
    "non-finite cell": (lambda f: _with(f, 7, "x2", np.nan), 1, 0, 499,
                        r"log row 7 \(counting from 0; k = 7\): x2 is missing or not finite"),
    "infinite input": (lambda f: _with(f, 9, "u1", np.inf), 1, 0, 499,
                       "u1 is missing or not finite"),
    "non-numeric cell": (lambda f: _with(f, 4, "x1", "abc"), 1, 0, 499,
                         r"x1 is not a number \('abc'\)"),
    "unsorted k": (lambda f: f.iloc[[0, 1, 2, 4, 3, *range(5, len(f))]].reset_index(drop=True),
                   1, 1, 499, "row k = 3 is missing .* k = 3 is out of order: an earlier row "
                              "has k = 4"),
    "duplicated k": (lambda f: pd.concat([f.iloc[:6], f.iloc[5:]], ignore_index=True), 1, 0,
                     501, "k = 5 is duplicated"),
    "missing rows": (lambda f: f.drop(index=[10, 11, 12]).reset_index(drop=True), 0, 3, 497,
                     r"rows k = 10..12 are missing \(k jumps from 9 to 13\)"),
    "fractional k": (lambda f: _with(f, 3, "k", 3.5), 1, 1, 499,
                     r"k is not an integer \(3.5\)"),
}


@pytest.mark.parametrize("damage", list(BAD_LOGS))
def test_an_unusable_row_is_refused_before_anything_is_learnt(damage, tmp_path):
    change, _, _, _, match = BAD_LOGS[damage]
    change(_log()).to_csv(tmp_path / "log.csv", index=False)
    with pytest.raises(ValidationError, match=match + ".*nothing was learnt.*on_invalid='skip'"):
        efuzzy.learn_log(tmp_path / "log.csv", out=tmp_path / "out")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("damage", list(BAD_LOGS))
def test_an_unusable_row_is_left_out_and_counted_with_skip(damage, tmp_path):
    change, skipped, missing, transitions, _ = BAD_LOGS[damage]
    result = efuzzy.learn_log(change(_log()), on_invalid="skip")
    metrics = result.metrics
    assert (metrics["skipped"], metrics["missing"]) == (skipped, missing)
    assert metrics["transitions"] == transitions  # no transition spans a left-out row
    assert np.isfinite(metrics["rmse"]) and metrics["rules"] > 10
    assert (result.rules == -1).sum() == skipped


def test_skipping_a_row_is_learning_without_it():
    """The skipped row's transitions are left out, exactly as two separate streams."""
    log = _log(200)
    skipped = efuzzy.learn_log(_with(log, 100, "x1", np.nan), "ss-fbem", on_invalid="skip")
    learner = efuzzy.make("learner", "ss-fbem")
    X, U = log[["x1", "x2"]].to_numpy(), log[["u1"]].to_numpy()
    for k in [*range(99), *range(101, 200)]:
        learner.learn_one(X[k], U[k], X[k + 1])
    assert skipped.rule_base.equals(learner.rule_base())


@pytest.mark.parametrize("columns, match", [
    (["x1", "x2", "u1"], "no column k"),
    (["k", "x1", "x3", "u1"], "has x3 but no column x2"),
    (["k", "x1", "x2"], "no input column u1.*add a column u1 of zeros"),
    (["k", "u1"], "no state column x1"),
])
def test_a_log_without_its_columns_is_refused_naming_them(columns, match):
    log = _log(20).rename(columns={"x2": "x3"}) if "x3" in columns else _log(20)
    with pytest.raises(ValidationError, match=match):
        efuzzy.learn_log(log[columns], on_invalid="skip")


def test_a_file_that_is_not_a_log_is_refused(tmp_path):
    (tmp_path / "log.parquet").write_bytes(b"PAR1 not really")
    with pytest.raises(ValidationError, match="cannot be read as a parquet table"):
        efuzzy.learn_log(tmp_path / "log.parquet")
    with pytest.raises(ValidationError, match="does not exist"):
        efuzzy.learn_log(tmp_path / "none.csv")
    with pytest.raises(ValidationError, match="ending in .parquet or .csv"):
        efuzzy.learn_log(tmp_path / "log.txt")


@pytest.mark.filterwarnings("ignore:overflow:RuntimeWarning",
                            "ignore:invalid value:RuntimeWarning")
def test_a_transition_the_learner_refuses_stops_learning_and_writes_nothing(tmp_path):
    log = _log(100)
    log.loc[60, "x1"] = 1e200  # finite, but too large for a finite RLS update
    with pytest.raises(ValidationError, match=r"log row 61 .*refused the transition into it.*"
                                              r"It had learnt 60 transitions.*nothing was written"):
        efuzzy.learn_log(log, out=tmp_path / "out")
    assert not (tmp_path / "out").exists()
    skipped = efuzzy.learn_log(log, on_invalid="skip", out=tmp_path / "out")
    assert skipped.metrics["rejected"] == 1 and (tmp_path / "out" / "state").is_dir()


def test_learning_again_replaces_the_results_whole(tmp_path):
    out = tmp_path / "out"
    efuzzy.learn_log(_log(200), "ss-fbem", {"rho": 0.3}, out=out)
    efuzzy.learn_log(_log(200), "ss-fbem", {"rho": 0.1}, out=out)
    assert OnlineController.load(out / "state").learner.rho == 0.1
    assert json.loads((out / "metrics.json").read_text())["learner"]["params"]["rho"] == 0.1
    assert len(list((out / "state").iterdir())) == 2
    (tmp_path / "file").write_text("")
    with pytest.raises(ValidationError, match="is a file"):
        efuzzy.learn_log(_log(20), out=tmp_path / "file")


def test_the_learn_command(tmp_path, capsys):
    _log().to_csv(tmp_path / "log.csv", index=False)
    argv = ["learn", str(tmp_path / "log.csv"), "--learner", "ss-fbem", "--param", "rho=0.3",
            "--param", "coordinates=minmax", "--param", "bounds=[[-1.5, 1.5], [-0.5, 0.5]]",
            "--out", str(tmp_path / "out"), "--designer", "fuzzy-lyapunov",
            "--designer-param", "zeta=2", "--input-limits", "[[-2, 2]]"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "| rules |" in printed and "| rmse |" in printed
    ctl = OnlineController.load(tmp_path / "out" / "state")
    assert ctl.controller.designer.zeta == 2.0 and ctl.input_limits.tolist() == [[-2.0, 2.0]]
    assert ctl.learner.coordinates == "minmax"
    _with(_log(), 5, "x1", np.nan).to_csv(tmp_path / "bad.csv", index=False)
    assert main(["learn", str(tmp_path / "bad.csv"), "--out", str(tmp_path / "o2")]) == 2
    assert "log row 5" in capsys.readouterr().err
    assert main(["learn", str(tmp_path / "bad.csv"), "--out", str(tmp_path / "o2"),
                 "--on-invalid", "skip"]) == 0
    assert main(["learn", str(tmp_path / "log.csv"), "--out", str(tmp_path / "o3"),
                 "--param", "rho"]) == 2
    assert "--param must be KEY=VALUE" in capsys.readouterr().err


def test_a_log_numbered_from_anywhere_saves_a_state_that_loads(tmp_path):
    log = _log(40).assign(k=lambda f: f["k"] - 60)  # k = -60 .. -20
    log = pd.concat([log.iloc[:1]] * 5 + [log], ignore_index=True)  # duplicates of the first
    result = efuzzy.learn_log(log, on_invalid="skip", out=tmp_path / "out")
    assert result.metrics["skipped"] == 5
    loaded = OnlineController.load(tmp_path / "out" / "state")
    assert loaded.k == 0 and loaded.learner.rule_base().equals(result.rule_base)
