"""Figures of the paper, drawn from plain data (arrays and DataFrames) in one house style.

Every function returns a :class:`matplotlib.figure.Figure` built without pyplot (no global
state, any backend; :func:`save` renders PNG through Agg), so it works in scripts, workers and
notebooks alike. New figures should start from :func:`figure` to share the style.

* :func:`phase_portrait` -- Fig. 2, the phase plane of the uncontrolled map.
* :func:`granule_partition` -- Fig. 3, granule supports ``[l, L]`` drawn over the data.
* :func:`rule_evolution` -- Fig. 4, rule count versus k.
* :func:`control_states` -- Fig. 5, states against k around the control window.
* :func:`control_phase` -- Fig. 6, the phase plane of the controlled run: convergence while
  the controller is on, return to the attractor after it is switched off.
* :func:`fault_response` -- states, input, change detections and rule count of a run whose
  plant changes (``studies/faults.toml``).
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
from matplotlib.ticker import MaxNLocator

from .errors import ValidationError

__all__ = ["STYLE", "figure", "save", "state_columns", "phase_portrait", "granule_partition",
           "rule_evolution", "control_states", "control_phase", "fault_response",
           "metric_lines"]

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


def _state_and_input_panels(axes: Sequence[Axes], part: pd.DataFrame, cols: list[str],
                            bands: Sequence[float] | None) -> None:
    """One panel per state column and one for ``u1`` against k, with the settling bands
    dashed at ``+-band`` on the state panels."""
    names = [f"$x_{{{c[1:]}}}(k)$" for c in cols] + ["$u(k)$"]
    for i, (ax, col, name) in enumerate(zip(axes, cols + ["u1"], names, strict=True)):
        ax.plot(part["k"], part[col], ".-", color=DATA_COLOR, ms=3, lw=0.9)
        if bands is not None and i < len(cols):
            for sign in (-1, 1):
                ax.axhline(sign * bands[i], color=GRANULE_COLOR, ls="--", lw=0.8,
                           label="2 % band" if sign > 0 and i == 0 else None)
        ax.set_ylabel(name)


def control_states(trajectory: pd.DataFrame, control: tuple[int, int],
                   bands: Sequence[float] | None = None, margin: int = 30,
                   title: str = "States around the control window") -> Figure:
    """Fig. 5: each state (and the input) against k, from ``margin`` steps before ``k_on``.

    Parameters
    ----------
    trajectory : closed-loop table with ``k``, ``x1..xn`` and ``u1`` (see
        :class:`efuzzy.simulation.SimulationResult`).
    control : ``(k_on, k_off)``; the window is shaded.
    bands : optional settling band per state, drawn as dashed lines at ``+-band``.
    """
    k_on, k_off = control
    cols = state_columns(trajectory)
    part = trajectory[(trajectory["k"] >= k_on - margin) & (trajectory["k"] < k_off + margin)]
    fig, axes = figure(len(cols) + 1, 1, width=7.0, height=1.9 * (len(cols) + 1), sharex=True)
    with rc_context(STYLE):
        for i, ax in enumerate(axes[:, 0]):
            ax.axvspan(k_on, k_off, color="tab:blue", alpha=0.08, lw=0,
                       label="control on" if i == 0 else None)
        _state_and_input_panels(axes[:, 0], part, cols, bands)
        axes[0, 0].legend(loc="upper right", ncols=2)
        axes[-1, 0].set_xlabel("time step $k$")
        fig.suptitle(title)
    return fig


def fault_response(trajectory: pd.DataFrame, control: tuple[int, int],
                   bands: Sequence[float] | None = None, change_at: int | None = None,
                   margin: int = 30, title: str = "Response to a change of the plant") -> Figure:
    """States, input, change detections and rule count against k around the control window.

    Parameters
    ----------
    trajectory : closed-loop table with ``k``, ``x1..xn``, ``u1``, ``rules`` and
        ``detections`` (see :class:`efuzzy.simulation.SimulationResult`).
    control : ``(k_on, k_off)``; the window is shaded.
    bands : settling band per state (default: 2 % of the largest ``|x_j|`` before ``k_on``,
        the paper's rule for a run regulated to the origin), drawn as dashed lines at
        ``+-band``.
    change_at : step at which the plant changes, drawn as a vertical line.
    """
    k_on, k_off = control
    cols = state_columns(trajectory)
    if bands is None:
        before = trajectory[trajectory["k"] < k_on]
        bands = [0.02 * float(before[c].abs().max()) for c in cols] if len(before) else None
    part = trajectory[(trajectory["k"] >= k_on - margin) & (trajectory["k"] < k_off + margin)]
    if part.empty:
        raise ValidationError(
            f"the trajectory has no step in [k_on - margin, k_off + margin) = "
            f"[{k_on - margin}, {k_off + margin}): nothing to draw")
    rows = len(cols) + 3
    fig, axes = figure(rows, 1, width=7.0, height=1.6 * rows, sharex=True)
    with rc_context(STYLE):
        _state_and_input_panels(axes[: len(cols) + 1, 0], part, cols, bands)
        hits = part[part["detections"] > 0]
        ax = axes[-2, 0]
        ax.vlines(hits["k"], 0, hits["detections"], color="tab:red", lw=1.5)
        ax.set_ylim(0, max(1, int(part["detections"].max())) + 0.5)
        ax.set_ylabel("detections")
        axes[-1, 0].step(part["k"], part["rules"], where="post", color=DATA_COLOR, lw=1.0)
        axes[-1, 0].set_ylabel("rules")
        for ax in axes[-2:, 0]:
            ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        for i, ax in enumerate(axes[:, 0]):
            ax.axvspan(k_on, k_off, color="tab:blue", alpha=0.08, lw=0,
                       label="control on" if i == 0 else None)
            if change_at is not None:
                ax.axvline(change_at, color="tab:red", ls=":", lw=1.0,
                           label="change" if i == 0 else None)
        axes[0, 0].legend(loc="upper right", ncols=3)
        axes[-1, 0].set_xlabel("time step $k$")
        fig.suptitle(title)
    return fig


def control_phase(trajectory: pd.DataFrame, control: tuple[int, int], after: int = 12,
                  title: str = "Phase plane: control on, then off") -> Figure:
    """Fig. 6: the uncontrolled attractor, the controlled approach and the escape after off.

    Steps before ``k_on`` are grey points; ``k_on .. k_off`` is drawn as a blue path with
    arrows (convergence); ``k_off .. k_off + after`` as a red path (back to the attractor).
    """
    k_on, k_off = control
    cols = state_columns(trajectory)[:2]
    k = trajectory["k"].to_numpy()
    pts = trajectory[cols].to_numpy()
    fig, axes = figure(width=6.5, height=5.0)
    ax = axes[0, 0]
    with rc_context(STYLE):
        _scatter(ax, pts[k < k_on], s=3, c="0.7", label=f"u = 0, k < {k_on}")
        for sel, color, label in (((k >= k_on) & (k <= k_off), "tab:blue",
                                   f"control on, {k_on} ≤ k ≤ {k_off}"),
                                  ((k >= k_off) & (k <= k_off + after), "tab:red",
                                   f"control off, k ≥ {k_off}")):
            path = pts[sel]
            ax.plot(path[:, 0], path[:, 1], "-", color=color, lw=0.8, alpha=0.7, label=label)
            if len(path) > 1:
                ax.quiver(path[:-1, 0], path[:-1, 1], np.diff(path[:, 0]), np.diff(path[:, 1]),
                          color=color, angles="xy", scale_units="xy", scale=1, width=0.004,
                          zorder=3)
        ax.plot([0], [0], "+", color="k", ms=10, mew=1.5, label="target $x^* = 0$")
        ax.set_title(title)
        ax.legend(loc="upper right", fontsize=8)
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
