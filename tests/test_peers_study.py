"""``studies/peers.toml``: every efuzzy learner x fuzzy-lyapunov and lqr on the Table 2
protocol, its pivots, and the deadbeat bound it quotes."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import efuzzy
from efuzzy.metrics import HENON_BANDS, settling_steps
from efuzzy.study import load
from efuzzy.study.report import pivot_tables

ROOT = Path(__file__).resolve().parents[1]
K_ON, K_OFF = 500, 600


@pytest.fixture(scope="module")
def study():
    return load(ROOT / "studies" / "peers.toml")


def configurations(study) -> list[dict]:
    out = []
    for run in study.runs():
        plugins = run.config["plugins"]
        out.append({"label": run.config["params"]["label"],
                    "learner": plugins["learner"]["name"],
                    "learner_params": plugins["learner"]["params"],
                    "designer": plugins["designer"]["name"],
                    "zeta": plugins["designer"]["params"].get("zeta"),
                    "params": run.config["params"]})
    return out


def test_every_learner_meets_both_designers_on_table_2s_protocol(study):
    rows = configurations(study)
    learners = {i.name for i in efuzzy.list_plugins("learner") if i.loaded}
    assert {"ss-fbem", "rls-affine", "ets", "sindy", "oracle"} <= learners
    for learner in learners:
        mine = [r for r in rows if r["learner"] == learner]
        assert {(r["designer"], r["zeta"]) for r in mine} == {
            ("fuzzy-lyapunov", 1.5), ("fuzzy-lyapunov", 1.1), ("lqr", None)}, learner
    for r in rows:
        p = r["params"]
        assert (p["steps"], p["control"], p["bands"]) == (700, [K_ON, K_OFF], list(HENON_BANDS))
    ssfbem = [r for r in rows if r["learner"] == "ss-fbem" and r["designer"] != "lqr"]
    pairs = {(r["learner_params"]["rho"], r["zeta"]) for r in ssfbem}
    assert len(ssfbem) == 12 and pairs == {(rho, zeta) for rho in (0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
                                           for zeta in (1.5, 1.1)}
    assert all(r["learner_params"]["rls_update"] == "active" for r in ssfbem)  # as table2


def test_labels_name_one_setting_and_the_oracle_as_an_oracle(study):
    rows = configurations(study)
    for label in {r["label"] for r in rows}:
        mine = [r for r in rows if r["label"] == label]
        assert len({r["learner"] for r in mine}) == 1, label
        per_cell = {(r["designer"], r["zeta"]) for r in mine}
        if mine[0]["learner"] != "ss-fbem":  # one configuration per pivot cell
            assert len(mine) == len(per_cell) == 3, label
    oracle = {r["label"] for r in rows if r["learner"] == "oracle"}
    assert len(oracle) == 1 and "ORACLE" in oracle.pop()
    assert not any("ORACLE" in r["label"] for r in rows if r["learner"] != "oracle")


def test_pivots_count_the_settling_configurations_and_take_medians_over_them(study):
    base = {c: None for c in study.config_columns}
    results = pd.DataFrame([
        {**base, "key": str(i), "seed": 0, "status": "ok", "label": label,
         "designer": "fuzzy-lyapunov", "zeta": 1.5, "rho": rho, "settling_steps": settle,
         "energy": energy, "max_abs_u": 1.0, "certified_fraction": 1.0, "rules": 3}
        for i, (label, rho, settle, energy) in enumerate([
            ("ss-fbem", 0.1, 4, 0.5), ("ss-fbem", 0.2, 6, 0.7), ("ss-fbem", 0.3, 20, 0.9),
            ("slow", None, None, 9.0)])])
    tables = {title.split(" (")[0].split(":")[0]: table
              for title, _, table in pivot_tables(study, results)}
    count = tables["Configurations that settle"]
    assert count.loc["ss-fbem"].iloc[0] == 3 and count.loc["slow"].iloc[0] == 0
    median = tables["Median settling steps over the configurations that settle"]
    assert median.loc["ss-fbem"].iloc[0] == 6 and np.isnan(median.loc["slow"].iloc[0])
    assert tables["Median energy"].loc["ss-fbem"].iloc[0] == pytest.approx(0.7)


def test_no_controller_settles_henon_in_fewer_than_two_steps_and_deadbeat_takes_two():
    """The input enters x1 only: x2(k_on + 1) = beta x1(k_on) whatever u(k_on) is. On the
    uncontrolled orbit x(k_on) lies outside the bands and x2(k_on + 1) too, so settling takes
    at least 2 steps; the deadbeat law of the exact map (x1(k + 1) = 0 at every step) takes 2."""
    plant = efuzzy.make("plant", "henon")
    x, u0 = plant.x0, np.zeros(1)
    for k in range(K_ON):
        x = plant.step(k, x, u0)
    bands = np.asarray(HENON_BANDS)
    assert np.any(np.abs(x) > bands) and abs(plant.beta * x[0]) > bands[1]
    states = [x]
    for k in range(K_ON, K_OFF - 1):
        u = -np.array([1.0 - plant.alpha * x[0] ** 2 + x[1]])  # x1(k + 1) = 0
        x = plant.step(k, x, u)
        states.append(x)
    assert settling_steps(np.array(states), bands) == 2


def test_the_docs_include_the_closed_loop_record_of_this_study_from_its_first_pivot(study):
    record = (ROOT / "benchmarks" / "results" / "peers-closed-loop.md").read_text().splitlines()
    page = (ROOT / "docs" / "peers.md").read_text()
    include = re.search(r'--8<-- "benchmarks/results/peers-closed-loop\.md:(\d+):"', page)
    assert include, "docs/peers.md does not include the closed-loop record"
    first = next(i for i, line in enumerate(record, 1) if line.startswith("## "))
    assert int(include.group(1)) == first
    assert record[0] == f"# {study.title}"
    expected = [title for title, _, _ in pivot_tables(study, pd.DataFrame())]
    assert [line[3:] for line in record if line.startswith("## ")] == expected
    assert f"{len(study.runs())} runs, {len(study.runs())} ok, 0 failed" in record[first - 3]
