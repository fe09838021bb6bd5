"""Figures of the paper, drawn from plain data (arrays and DataFrames) in one house style.

Every function returns a :class:`matplotlib.figure.Figure` built without pyplot (no global
state, any backend; :func:`save` renders PNG through Agg), so it works in scripts, workers and
notebooks alike. New figures should start from :func:`figure` to share the style.

* :func:`phase_portrait` -- Fig. 2, the phase plane of the uncontrolled map.
* :func:`granule_partition` -- Fig. 3, granule supports ``[l, L]`` drawn over the data.
* :func:`rule_evolution` -- Fig. 4, rule count versus k.
* :func:`metric_lines` -- a metric against a parameter, one line per group (study reports).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib import rc_context
from matplotlib.axes import Axes
from matplotlib.collections import PatchCollection
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

__all__ = ["STYLE", "figure", "save", "state_columns", "phase_portrait", "granule_partition",
           "rule_evolution", "metric_lines"]

#: rcParams of every efuzzy figure.
STYLE: dict[str, Any] = {
    "font.size": 10, "axes.titlesize": 11, "axes.labelsize": 10, "legend.fontsize": 9,
    "xtick.labelsize": 9, "ytick.labelsize": 9, "axes.grid": True, "grid.alpha": 0.3,
    "axes.spines.top": False, "axes.spines.right": False, "figure.dpi": 100,
    "savefig.dpi": 150, "lines.linewidth": 1.4,
}
#: Colour of data points and of the granule outlines.
DATA_COLOR, GRANULE_COLOR = "0.25", "tab:red"


def figure(nrows: int = 1, ncols: int = 1, width: float = 6.0, height: float = 4.5,
           **kwargs: Any) -> tuple[Figure, np.ndarray]:
    """A styled figure and its (nrows, ncols) array of axes."""
    with rc_context(STYLE):
        fig = Figure(figsize=(width, height), layout="constrained")
        axes = fig.subplots(nrows, ncols, squeeze=False, **kwargs)
    return fig, axes


def save(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` as PNG (through Agg) and return the path."""
    path = Path(path)
    with rc_context(STYLE):
        fig.savefig(path, format="png", bbox_inches="tight")
    return path


def state_columns(df: pd.DataFrame) -> list[str]:
    """State columns ``x1, x2, ...`` of a trajectory table, in order."""
    cols = [c for c in df.columns if re.fullmatch(r"x\d+", str(c))]
    return sorted(cols, key=lambda c: int(c[1:]))


def _states(data: pd.DataFrame | np.ndarray) -> np.ndarray:
    if isinstance(data, pd.DataFrame):
        data = data[state_columns(data)].to_numpy()
    states = np.asarray(data, dtype=float)
    if states.ndim != 2 or states.shape[1] < 2:
        raise ValueError(f"states must be an (N, >=2) array, got shape {states.shape}")
    return states


def _scatter(ax: Axes, states: np.ndarray, **kwargs: Any) -> None:
    ax.scatter(states[:, 0], states[:, 1], s=kwargs.pop("s", 3), c=kwargs.pop("c", DATA_COLOR),
               linewidths=0, **kwargs)
    ax.set_xlabel("$x_1(k)$")
    ax.set_ylabel("$x_2(k)$")


def phase_portrait(states: pd.DataFrame | np.ndarray, title: str = "Phase plane",
                   fixed_points: np.ndarray | None = None) -> Figure:
    """Fig. 2: ``x2`` against ``x1`` for every step of a trajectory.

    Parameters
    ----------
    states : (N, n) states, or a trajectory table with columns ``x1, x2, ...``.
    fixed_points : optional (p, 2) points to mark.
    """
    pts = _states(states)
    fig, axes = figure(width=6.0, height=4.5)
    ax = axes[0, 0]
    with rc_context(STYLE):
        _scatter(ax, pts, s=4, label=f"$x(k)$, k = 0..{len(pts) - 1}")
        if fixed_points is not None:
            fp = np.atleast_2d(fixed_points)
            ax.plot(fp[:, 0], fp[:, 1], "x", color=GRANULE_COLOR, ms=8, mew=2,
                    label="fixed points")
        ax.set_title(title)
        ax.legend(loc="upper right", markerscale=2)
    return fig


def granule_partition(panels: Sequence[tuple[str, pd.DataFrame, pd.DataFrame | np.ndarray]],
                      ncols: int = 2, title: str = "") -> Figure:
    """Fig. 3: granule supports ``[l1, L1] x [l2, L2]`` drawn over the data, one panel each.

    Parameters
    ----------
    panels : ``(label, granules, states)`` per panel; ``granules`` has columns
        ``l1, L1, l2, L2`` (see :func:`efuzzy.prediction.granule_table`), ``states`` is as
        for :func:`phase_portrait`.
    """
    if not panels:
        raise ValueError("granule_partition needs at least one panel")
    nrows = -(-len(panels) // ncols)
    ncols = min(ncols, len(panels))
    fig, axes = figure(nrows, ncols, width=5.0 * ncols, height=3.9 * nrows,
                       sharex=True, sharey=True)
    with rc_context(STYLE):
        for ax, (label, granules, states) in zip(axes.flat, panels, strict=False):
            _scatter(ax, _states(states), s=3, zorder=1)
            rects = [Rectangle((g.l1, g.l2), g.L1 - g.l1, g.L2 - g.l2)
                     for g in granules.itertuples()]
            ax.add_collection(PatchCollection(rects, facecolor=to_rgba(GRANULE_COLOR, 0.10),
                                              edgecolor=GRANULE_COLOR, linewidth=1.0,
                                              zorder=2))
            ax.set_title(f"{label}: {len(granules)} granules")
            ax.label_outer()
        for ax in list(axes.flat)[len(panels):]:
            ax.set_visible(False)
        if title:
            fig.suptitle(title)
    return fig


def rule_evolution(histories: Mapping[str, pd.DataFrame], title: str = "Rule-base evolution"
                   ) -> Figure:
    """Fig. 4: rule count against k, one line per history.

    Parameters
    ----------
    histories : ``label -> table`` with columns ``k`` and ``rules``.
    """
    fig, axes = figure(width=6.5, height=4.2)
    ax = axes[0, 0]
    with rc_context(STYLE):
        colors = _colors(len(histories))
        for color, (label, hist) in zip(colors, histories.items(), strict=True):
            ax.step(hist["k"], hist["rules"], where="post", color=color,
                    label=f"{label} ({int(hist['rules'].iloc[-1])} rules)")
        ax.set_xlabel("time step $k$")
        ax.set_ylabel("number of rules $c$")
        ax.set_title(title)
        ax.legend(loc="upper left", ncols=2)
    return fig


def metric_lines(df: pd.DataFrame, x: str, y: str, hue: str | None = None,
                 title: str = "") -> Figure:
    """A metric against a parameter, one line per value of ``hue`` (mean over the rest)."""
    fig, axes = figure(width=6.0, height=4.2)
    ax = axes[0, 0]
    groups = [(None, df)] if hue is None else list(df.groupby(hue, sort=True))
    with rc_context(STYLE):
        for color, (name, part) in zip(_colors(len(groups)), groups, strict=True):
            line = part.groupby(x, sort=True)[y].mean()
            ax.plot(line.index, line.to_numpy(dtype=float), "o-", color=color,
                    label=None if hue is None else f"{hue} = {name}")
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        ax.set_title(title or f"{y} against {x}")
        if hue is not None:
            ax.legend()
    return fig


def _colors(n: int) -> list:
    from matplotlib import colormaps

    cmap = colormaps["viridis"]
    return [cmap(v) for v in np.linspace(0.0, 0.9, max(n, 1))]
