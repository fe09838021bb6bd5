"""Reports: figures drawn from each run's own parameters, only complete files left."""

from __future__ import annotations

import pandas as pd

from efuzzy import plots
from efuzzy.study import run_study
from efuzzy.study.report import FIGURE_KINDS
from efuzzy.study.spec import FIGURES, Study

# the control window is a grid axis, the figure picks one window by its (list) value
WINDOWS = '''
name = "windows"
experiment = "closed-loop"
[params]
history = true
[plant]
name = "henon"
[learner]
name = "ss-fbem"
[[grid.zip]]
"params.control" = [[20, 30], [25, 35]]
"params.bands" = [[0.1, 0.1], [0.2, 0.05]]
"params.steps" = [30, 35]
[[figures]]
kind = "control-states"
file = "states.png"
where = { control = [25, 35] }
[[figures]]
kind = "control-phase"
file = "phase.png"
where = { control = [20, 30] }
'''


def test_every_figure_kind_has_a_schema_and_a_drawing_function():
    assert list(FIGURE_KINDS) == list(FIGURES)


def test_control_figures_use_the_window_and_bands_of_the_run_they_draw(tmp_path, monkeypatch):
    drawn = {}

    def spy(name):
        real = getattr(plots, name)

        def draw(trajectory, control, *args, **kwargs):
            drawn[name] = (len(trajectory), control, args[0] if args else None)
            return real(trajectory, control, *args, **kwargs)
        return draw

    for name in ("control_states", "control_phase"):
        monkeypatch.setattr(plots, name, spy(name))
    result = run_study(Study.from_text(WINDOWS, "windows.toml"), tmp_path, progress="quiet")
    assert result.failed == 0 and "not drawn" not in result.summary
    assert drawn["control_states"] == (35, (25, 35), [0.2, 0.05])
    assert drawn["control_phase"] == (30, (20, 30), None)
    # every output in place, no temporary file left
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == [".writers", "phase.png", "results.csv", "results.parquet", "states.png",
                     "store", "study.json", "study.toml", "summary.md"]
    assert list((tmp_path / ".writers").iterdir()) == []
    assert len(pd.read_parquet(tmp_path / "results.parquet")) == 2


FAULT = '''
name = "fault"
experiment = "closed-loop"
[params]
history = true
steps = 120
control = [60, 120]
change_at = 90
[plant]
name = "henon-tv"
[plant.params]
constant = [[90, 1.0], [90, 1.15]]
[learner]
name = "ss-fbem"
[designer]
name = "lqr"
[[figures]]
kind = "fault-response"
file = "fault.png"
'''


def test_the_fault_figure_draws_the_change_and_the_detections_of_its_run(tmp_path,
                                                                         monkeypatch):
    drawn = {}
    real = plots.fault_response

    def spy(trajectory, control, bands, change_at, **kwargs):
        drawn.update(control=control, change_at=change_at, columns=set(trajectory.columns))
        return real(trajectory, control, bands, change_at, **kwargs)

    monkeypatch.setattr(plots, "fault_response", spy)
    result = run_study(Study.from_text(FAULT, "fault.toml"), tmp_path, progress="quiet")
    assert result.failed == 0 and "not drawn" not in result.summary
    assert drawn["control"] == (60, 120) and drawn["change_at"] == 90
    assert {"detections", "detection_rules", "detection_statistic", "rules"} <= drawn["columns"]
    assert (tmp_path / "fault.png").stat().st_size > 0
    row = result.results.iloc[0]
    assert {"recovery_steps", "detection_delay", "detections_before_change"} <= set(row.index)
