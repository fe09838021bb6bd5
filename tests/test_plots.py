"""Figures: the right artists from the data given, PNG output."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from matplotlib.collections import PatchCollection
from matplotlib.figure import Figure

from efuzzy import plots
from efuzzy.learners.ssfbem import SSFBeM
from efuzzy.prediction import granule_table, predict_stream


@pytest.fixture(scope="module")
def runs():
    return {rho: predict_stream("henon", SSFBeM(rho=rho), steps=150) for rho in (0.2, 0.5)}


def test_phase_portrait_plots_every_state(runs, tmp_path):
    traj = runs[0.2].trajectory
    fig = plots.phase_portrait(traj, title="Fig. 2", fixed_points=[[0.6314, 0.1894]])
    assert isinstance(fig, Figure)
    ax = fig.axes[0]
    np.testing.assert_allclose(ax.collections[0].get_offsets(), traj[["x1", "x2"]].to_numpy())
    assert ax.get_title() == "Fig. 2" and ax.get_xlabel() == "$x_1(k)$"
    path = plots.save(fig, tmp_path / "f.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_granule_partition_draws_one_rectangle_per_granule(runs):
    panels = [(f"ρ = {rho}", granule_table(r.rule_base), r.trajectory)
              for rho, r in runs.items()]
    fig = plots.granule_partition(panels, ncols=2, title="Fig. 3")
    visible = [ax for ax in fig.axes if ax.get_visible()]
    assert len(visible) == 2
    for ax, (rho, r) in zip(visible, runs.items(), strict=True):
        patches = [c for c in ax.collections if isinstance(c, PatchCollection)][0]
        table = granule_table(r.rule_base)
        assert len(patches.get_paths()) == len(table) == r.metrics["rules"]
        assert ax.get_title() == f"ρ = {rho}: {len(table)} granules"
        first = patches.get_paths()[0].vertices
        assert first[:, 0].min() == pytest.approx(table["l1"].iloc[0])
        assert first[:, 1].max() == pytest.approx(table["L2"].iloc[0])


def test_granule_partition_hides_unused_panels_and_rejects_none(runs):
    r = runs[0.5]
    fig = plots.granule_partition([("a", granule_table(r.rule_base), r.trajectory)] * 3)
    assert [ax.get_visible() for ax in fig.axes] == [True, True, True, False]
    with pytest.raises(ValueError, match="at least one panel"):
        plots.granule_partition([])


def test_rule_evolution_one_step_line_per_history(runs):
    fig = plots.rule_evolution({f"ρ = {rho}": r.trajectory for rho, r in runs.items()})
    ax = fig.axes[0]
    assert len(ax.lines) == 2
    assert [t.get_text() for t in ax.get_legend().get_texts()] == [
        f"ρ = {rho} ({r.metrics['rules']} rules)" for rho, r in runs.items()]
    np.testing.assert_array_equal(ax.lines[0].get_ydata(), runs[0.2].trajectory["rules"])


def test_metric_lines_averages_over_the_other_columns():
    df = pd.DataFrame({"rho": [0.1, 0.1, 0.2, 0.2, 0.1, 0.2], "designer": list("aabbbb"),
                       "energy": [1.0, 3.0, 5.0, 7.0, 2.0, 4.0]})
    fig = plots.metric_lines(df, "rho", "energy", hue="designer")
    ax = fig.axes[0]
    lines = {t.get_text(): line for t, line in
             zip(ax.get_legend().get_texts(), ax.lines, strict=True)}
    np.testing.assert_allclose(lines["designer = a"].get_ydata(), [2.0])
    np.testing.assert_allclose(lines["designer = b"].get_ydata(), [2.0, 16.0 / 3.0])


def test_states_must_be_two_dimensional():
    with pytest.raises(ValueError, match="states must be an"):
        plots.phase_portrait(np.zeros(5))
