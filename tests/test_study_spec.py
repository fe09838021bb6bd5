"""Study files: validation messages, grid expansion, run keys and column names."""

from __future__ import annotations

import hashlib
import json
import re
import subprocess
import sys
import tracemalloc
from pathlib import Path

import pytest

from efuzzy.errors import ConfigError
from efuzzy.study.spec import Study, _column_names, load

ROOT = Path(__file__).resolve().parents[1]

BASE = '''
experiment = "prediction"
[params]
steps = 20
[plant]
name = "henon"
[learner]
name = "ss-fbem"
'''


def study(extra: str = "", base: str = BASE) -> Study:
    return Study.from_text(base + extra, "test.toml")


def problems(text: str) -> str:
    with pytest.raises(ConfigError) as info:
        Study.from_text(text, "bad.toml")
    return str(info.value)


# ----------------------------------------------------------------- validation
def test_unknown_top_level_key_is_named_with_the_closest_alternative():
    msg = problems(BASE + '[gird]\n"learner.rho" = [0.1]\n')
    assert "bad.toml" in msg and "'gird'" in msg and "did you mean 'grid'" in msg


def test_unknown_plugin_name_suggests_the_registered_one():
    msg = problems(BASE.replace('"ss-fbem"', '"ss-fbm"'))
    assert "'ss-fbm'" in msg and "did you mean 'ss-fbem'" in msg


def test_unknown_experiment_suggests_the_registered_one():
    msg = problems(BASE.replace('"prediction"', '"predction"'))
    assert "'predction'" in msg and "did you mean 'prediction'" in msg


def test_plugin_params_are_validated_by_instantiation():
    msg = problems(BASE + '[learner.params]\nrho = 1.5\n')
    assert "rho must lie in (0, 1), got 1.5" in msg
    msg = problems(BASE + '[learner.params]\nrhoo = 0.3\n')
    assert "'rhoo'" in msg and "did you mean 'rho'" in msg


def test_bad_values_in_a_grid_name_the_configuration():
    msg = problems(BASE + '[grid]\n"learner.rho" = [0.2, 0.0]\n')
    assert "rho must lie in (0, 1), got 0.0" in msg and "{'rho': 0.0}" in msg


def test_plugin_params_at_the_wrong_level_get_a_hint():
    msg = problems(BASE + 'rho = 0.3\n')
    assert "unknown key 'rho'" in msg and "[learner.params]" in msg


def test_every_problem_is_reported_at_once():
    text = BASE.replace('"henon"', '"henonn"') + '[params2]\n[grid]\n"lerner.rho" = [0.1]\n'
    msg = problems(text)
    assert "3 problems" in msg
    assert "'henonn'" in msg and "'params2'" in msg and "did you mean 'learner'" in msg


def test_experiment_params_are_checked_by_name_and_type():
    msg = problems(BASE.replace("steps = 20", "step = 20"))
    assert "unknown experiment parameter 'step'" in msg and "did you mean 'steps'" in msg
    msg = problems(BASE.replace("steps = 20", 'steps = "many"'))
    assert "'steps' must be of type int" in msg


def test_unused_and_missing_plugin_sections():
    assert "experiment uses only plant, learner" in problems(BASE + '[designer]\nname="lqr"\n')
    msg = problems(BASE.replace('[learner]\nname = "ss-fbem"\n', ""))
    assert "needs a [learner] section" in msg


def test_grid_shape_errors():
    assert "non-empty list" in problems(BASE + '[grid]\n"learner.rho" = 0.1\n')
    assert "unknown section 'learnr'" in problems(BASE + '[grid]\n"learnr.rho" = [0.1]\n')
    msg = problems(BASE + '[grid]\n[[grid.zip]]\n"learner.rho" = [0.1, 0.2]\n'
                   '"params.steps" = [10]\n')
    assert "equal lengths" in msg
    assert "varied more than once" in problems(
        BASE + '[grid]\n"learner.rho" = [0.1]\n[[grid.zip]]\n"learner.rho" = [0.2]\n')


def test_published_figures_pivots_and_seeds_are_validated():
    msg = problems(BASE + '[published]\non = ["rho"]\ncolumns = ["rho", "rules"]\n'
                   'rows = [[0.1, 60], [0.2]]\n')
    assert "row 2 must have 2 values" in msg
    assert "did you mean 'granules'" in problems(BASE + '[[figures]]\nkind = "granule"\n')
    assert "aggfunc 'avg'" in problems(
        BASE + '[[report.pivot]]\nindex = "rho"\nvalues = "rmse"\naggfunc = "avg"\n')
    assert "either 'seeds' or 'repetitions'" in problems(
        "seeds = [1]\nrepetitions = 2\n" + BASE)
    assert "'on' column(s) ['zeta']" in problems(
        BASE + '[grid]\n"learner.rho" = [0.1]\n[published]\non = ["zeta"]\n'
        'columns = ["zeta", "rules"]\nrows = [[1.1, 3]]\n')


def test_invalid_toml_and_missing_file_are_config_errors():
    assert "not valid TOML" in problems("experiment = \n")
    with pytest.raises(ConfigError, match="cannot read study file"):
        load("/nonexistent/study.toml")


# ------------------------------------------------------------------ expansion
def test_product_zip_union_and_seeds():
    s = study(
        '[[grid]]\n"learner.rho" = [0.1, 0.2]\n'
        '[[grid.zip]]\n"params.steps" = [10, 20]\n"plant.alpha" = [1.4, 1.3]\n'
        '[[grid]]\n"learner.rho" = [0.2, 0.5]\n"params.steps" = [10]\n"plant.alpha" = [1.4]\n',
        base="repetitions = 2\n" + BASE)
    combos = [(r.columns["rho"], r.columns["steps"], r.columns["alpha"]) for r in s.runs()]
    # block 1: 2 x 2 zipped = 4 configs; block 2 adds (0.5, 10, 1.4) only (0.2 is a duplicate)
    assert combos[::2] == [(0.1, 10, 1.4), (0.1, 20, 1.3), (0.2, 10, 1.4), (0.2, 20, 1.3),
                           (0.5, 10, 1.4)]
    assert [r.seed for r in s.runs()] == [0, 1] * 5
    assert len({r.key for r in s.runs()}) == 10


def test_skip_rules_drop_matching_configurations():
    s = study('[grid]\n"learner.rho" = [0.1, 0.2, 0.3]\n"params.steps" = [10, 20]\n'
              '[[skip]]\n"learner.rho" = [0.1, 0.3]\n"params.steps" = 20\nreason = "slow"\n')
    combos = [(r.columns["rho"], r.columns["steps"]) for r in s.runs()]
    assert combos == [(0.1, 10), (0.2, 10), (0.2, 20), (0.3, 10)]
    assert "leave no run" in problems(
        BASE + '[grid]\n"learner.rho" = [0.1]\n[[skip]]\n"learner.name" = "ss-fbem"\n')


def test_keys_depend_on_configuration_and_seed_only():
    a = study(base="seeds = [3]\n" + BASE).runs()[0]
    reordered = ('seeds = [3]\nexperiment = "prediction"\n[learner]\nname = "ss-fbem"\n'
                 '[plant]\nname = "henon"\n[params]\nsteps = 20\n')
    b = Study.from_text(reordered).runs()[0]
    assert a.key == b.key and len(a.key) == 16
    c = study(base="seeds = [4]\n" + BASE).runs()[0]
    d = study(base="seeds = [3]\n" + BASE.replace("steps = 20", "steps = 21")).runs()[0]
    assert len({a.key, c.key, d.key}) == 3


def test_config_has_the_experiment_contract_shape():
    run = study('[learner.params]\nrho = 0.4\n').runs()[0]
    assert run.config == {
        "experiment": "prediction",
        "plugins": {"plant": {"name": "henon", "params": {}},
                    "learner": {"name": "ss-fbem", "params": {"rho": 0.4}}},
        "params": {"steps": 20, "history": False, "on_invalid": "raise"},
    }


def test_columns_are_bare_names_unless_ambiguous():
    s = study('[plant.params]\nx0 = [0.5, 0.0]\n[grid]\n"learner.rho" = [0.1]\n'
              '"plant.alpha" = [1.4]\n')
    cols = s.runs()[0].columns
    assert cols == {"plant": "henon", "x0": "[0.5,0.0]", "alpha": 1.4, "learner": "ss-fbem",
                    "rho": 0.1, "steps": 20, "history": False, "on_invalid": "raise"}
    # a name used by two sections, or a reserved one, keeps its section prefix
    config = {"plugins": {"designer": {"name": "lqr", "params": {"zeta": 1.5, "seed": 1}},
                          "solver": {"name": "scs", "params": {"zeta": 2}}},
              "params": {"steps": 3}}
    names = _column_names([config])
    assert names == {("designer", "name"): "designer", ("designer", "zeta"): "designer.zeta",
                     ("designer", "seed"): "designer.seed", ("solver", "name"): "solver",
                     ("solver", "zeta"): "solver.zeta", ("params", "steps"): "steps"}


def test_keys_are_the_hash_of_the_canonical_configuration_and_seed():
    s = study('[grid]\n"learner.rho" = [0.1, 0.2]\n', base="seeds = [3, 0, 12]\n" + BASE)
    for run in s.runs():
        text = json.dumps({"config": run.config, "seed": run.seed}, sort_keys=True,
                          separators=(",", ":"))
        assert run.key == hashlib.sha256(text.encode()).hexdigest()[:16]
    assert [r.key for r in s.runs()] == [s.runs()[i].key for i in range(len(s.runs()))]
    assert s.runs()[-1] == s.runs()[5] and s.runs()[1:3] == list(s.runs())[1:3]
    assert s.run(s.runs()[4].key) == s.runs()[4]


def test_a_million_repetitions_load_without_expanding_them():
    tracemalloc.start()
    try:
        s = study(base="repetitions = 1000000\n" + BASE)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert len(s.runs()) == 1_000_000 and s.runs()[999_999].seed == 999_999
    assert peak < 20e6, f"loading allocated {peak / 1e6:.0f} MB"


# ------------------------------------------------- the published data table
def test_the_published_data_table_and_the_old_name():
    s = study('[grid]\n"learner.rho" = [0.1]\n[published]\non = ["rho"]\n'
              'columns = ["rho", "rules"]\nrows = [[0.1, 3]]\n')
    assert s.published["rows"] == [[0.1, 3]]
    msg = problems(BASE + '[reference]\non = ["rho"]\ncolumns = ["rho", "rules"]\n'
                   'rows = [[0.1, 3]]\n')
    assert "[reference] is now called [published]" in msg


def test_no_study_file_uses_the_old_table_name():
    for path in sorted(ROOT.glob("studies/*.toml")) + sorted(ROOT.glob("docs/**/*.md")):
        assert not re.search(r"^\[reference\]", path.read_text(), re.M), path


# ------------------------------------------- entries that would fail later
CLOSED = '''
experiment = "closed-loop"
[params]
steps = 30
control = [20, 30]
[plant]
name = "henon"
[learner]
name = "ss-fbem"
'''


@pytest.mark.parametrize("extra, base, expected", [
    ('[[report.pivot]]\nwhere = "rho"\nindex = "steps"\nvalues = "rmse"\n', BASE,
     ["'where' must be a table", "'rho'"]),
    ('[grid]\n"learner.rho" = [0.1]\n[[report.pivot]]\nindex = "rho"\ncolumns = "rho"\n'
     'values = "rmse"\n', BASE, ["['rho'] cannot be both 'index' and 'columns'"]),
    ('[[report.pivot]]\nindex = 3\nvalues = "rmse"\n', BASE, ["'index' must be a column name",
                                                            "got 3"]),
    ('[[figures]]\nkind = ["phase-portrait"]\n', BASE, ["unknown figure kind ['phase-portrait']",
                                                        "valid: phase-portrait"]),
    ('[[figures]]\nkind = "granules"\nby = 3\n', BASE, ["'by' must be one column name", "got 3"]),
    ('', CLOSED.replace("[params]", '[params]\nreference = {kind = ["sinusoid"]}'),
     ["reference['kind'] must be one of", "['sinusoid']"]),
    ('', CLOSED.replace("[params]", "[params]\nx0 = [1.0, 0.0, 0.0]"),
     ["x0 must have length 2", "length 3"]),
    ('[[grid]]\n"plant.name" = ["henon", "henon-3d"]\n"params.x0" = [[1.0, 0.0]]\n', CLOSED,
     ["x0 must have length 3", "configuration plant=henon-3d"]),
    ('', "seeds = [-1, 2]\n" + CLOSED, ["seed must be an integer in [0, inf], got -1"]),
    ('', CLOSED.replace("[params]", "[params]\nbands = [0.1]"), ["bands must have length 2"]),
    ('', CLOSED.replace("[params]", '[params]\nfallback = "bogus"'),
     ["fallback must be one of", "'bogus'"]),
    ('[solver]\nname = "scs"\n[solver.params]\ntime_limit = 0.0\n', CLOSED,
     ["time_limit must lie in (0, inf)"]),
])
def test_entries_that_would_fail_after_loading_are_refused_at_load(extra, base, expected):
    msg = problems(base + extra)
    for text in expected:
        assert text in msg, msg


def test_a_study_json_that_is_not_a_study_is_a_config_error(tmp_path):
    (tmp_path / "study.json").write_text("{not json")
    with pytest.raises(ConfigError, match="study.json.*not a saved study.*--force"):
        Study.from_store(tmp_path)
    (tmp_path / "study.json").write_text("[1, 2]")
    with pytest.raises(ConfigError, match="JSON list, not a table"):
        Study.from_store(tmp_path)
    with pytest.raises(ConfigError, match="a study is a table"):
        Study.from_dict([1, 2])
    with pytest.raises(ConfigError, match="holds no study"):
        Study.from_store(tmp_path / "nothing")


def test_from_store_gives_back_the_study_with_its_runs(tmp_path):
    s = study('[grid]\n"learner.rho" = [0.1, 0.2]\n', base="seeds = [0, 1]\n" + BASE)
    (tmp_path / "study.json").write_text(json.dumps(s.data))
    (tmp_path / "study.toml").write_text(s.text)
    back = Study.from_store(tmp_path)
    assert back.name == "test" and back.text == s.text
    assert [r.key for r in back.runs()] == [r.key for r in s.runs()]


# ----------------------------------------------------------------- figures
CONTROL_GRID = CLOSED.replace("control = [20, 30]\n", "history = true\n") + '''
[[grid.zip]]
"params.control" = [[20, 30], [25, 35]]
"params.bands" = [[0.1, 0.1], [0.2, 0.05]]
"params.steps" = [30, 35]
'''


def test_a_list_valued_where_selects_the_run_with_that_list():
    s = study('[[figures]]\nkind = "control-states"\nwhere = { control = [25, 35] }\n',
              base=CONTROL_GRID)
    assert [s._configs[i]["params"]["control"] for i in s.matching({"control": [25, 35]})] == [
        [25, 35]]
    both = s.matching({"control": [[20, 30], [25, 35]]})  # a list of lists: any of them
    assert len(both) == 2 and s.matching({"steps": [30, 35]}) == both


@pytest.mark.parametrize("figure, expected", [
    ('kind = "control-states"\nwhere = { control = [520, 620] }\n',
     "selects no run; the values of those columns are {'control': ['[20,30]', '[25,35]']}"),
    ('kind = "phase-portrait"\nwhere = { seed = 7 }\n', "selects no run"),
    ('kind = "metric"\nx = "rho"\ny = "rmse"\n', "'x' column(s) ['rho']"),
])
def test_a_figure_that_selects_nothing_is_refused_at_load(figure, expected):
    assert expected in problems(CONTROL_GRID + "[[figures]]\n" + figure)


def test_a_figure_whose_runs_store_no_trajectory_is_refused_at_load():
    msg = problems(CONTROL_GRID.replace("history = true", "history = false")
                   + '[[figures]]\nkind = "control-phase"\n')
    assert "draws the runs' trajectory tables" in msg and "history = true" in msg
    msg = problems(BASE + '[[figures]]\nkind = "control-states"\n')
    assert "needs the experiment parameter 'control'" in msg
    msg = problems(CONTROL_GRID.replace('"params.control" = [[20, 30], [25, 35]]',
                                        '"params.control" = [[20, 30], "none"]')
                   + '[[figures]]\nkind = "control-states"\n')
    assert "control" in msg


def test_a_fault_response_figure_needs_the_change_step_of_the_runs_it_draws():
    msg = problems(CONTROL_GRID + '[[figures]]\nkind = "fault-response"\n')
    assert "needs [params] change_at to be set" in msg and "null in 2 of them" in msg
    changing = CONTROL_GRID.replace("history = true\n", "history = true\nchange_at = 25\n")
    msg = problems(changing + '[[figures]]\nkind = "fault-response"\nchange_at = 25\n')
    assert "unknown key 'change_at'" in msg  # the step is the run's, not the figure's
    assert study('[[figures]]\nkind = "fault-response"\n', base=changing).figures


def test_a_change_step_outside_the_run_is_refused_at_load():
    msg = problems(CLOSED.replace("control = [20, 30]\n",
                                  "control = [20, 30]\nchange_at = 30\n"))
    assert "change_at must be an integer in [0, 29], got 30" in msg


def test_validating_a_study_imports_no_plotting_stack():
    code = ("import sys\nfrom efuzzy.study import load\n"
            "for name in ('table1', 'table2', 'robustness', 'faults'):\n"
            f"    load({str(ROOT / 'studies')!r} + '/' + name + '.toml')\n"
            "assert 'efuzzy.study.report' not in sys.modules\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib'))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("value, expected", [
    (None, "values [None] are not of the kind"),
    ("0.1", "values ['0.1'] are not of the kind of the study's 'rho' values (number)"),
])
def test_published_rows_must_match_the_column_they_join(value, expected):
    data = {"experiment": "prediction", "plant": {"name": "henon"},
            "learner": {"name": "ss-fbem"}, "grid": {"learner.rho": [0.1]},
            "published": {"on": ["rho"], "columns": ["rho", "rules"], "rows": [[value, 5]]}}
    with pytest.raises(ConfigError, match=re.escape(expected)):
        Study.from_dict(data)
