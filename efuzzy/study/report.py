"""Reports of a study from its store: result files, ``summary.md`` and figures.

:func:`write_outputs` is what both ``efuzzy run`` (:func:`run_study`) and ``efuzzy report
DIR`` (:func:`report`) end with, so a report rebuilt from the store alone is identical to the
one written by the run. Every output file is written atomically, so a report running next
to a study, or killed, never leaves half a file.

``summary.md`` holds the side-by-side table with the study's published data (mean over
seeds), the pivot tables chosen in ``[[report.pivot]]`` (each with a standard plot: the metric
against the index, one line per ``columns`` value) and the failed runs. Figures listed in
``[[figures]]`` are drawn by the functions in :data:`FIGURE_KINDS` (their options and what
they read are :data:`efuzzy.study.spec.FIGURES`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .. import plots
from ..errors import EfuzzyError
from .runner import run_pending
from .spec import Study
from .store import Store

__all__ = ["FIGURE_KINDS", "StudyResult", "markdown_table", "side_by_side", "pivot_tables",
           "main_table", "summary", "write_outputs", "report", "run_study"]


def _fmt(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "--"
    if isinstance(value, (bool, np.bool_)):
        return str(bool(value)).lower()
    if isinstance(value, (float, np.floating)):
        return f"{value:.4g}"
    return str(value)


def markdown_table(df: pd.DataFrame, index: bool = False) -> str:
    """A GitHub-flavoured Markdown table (missing values as ``--``)."""
    if index:
        df = df.reset_index()
    header = [" / ".join(_fmt(p) for p in c if p != "") if isinstance(c, tuple) else str(c)
              for c in df.columns]
    rows = [[_fmt(v) for v in row] for row in df.itertuples(index=False, name=None)]
    widths = [max([len(h)] + [len(r[i]) for r in rows]) for i, h in enumerate(header)]

    def line(cells: list[str]) -> str:
        return "| " + " | ".join(c.rjust(w) for c, w in zip(cells, widths, strict=True)) + " |"

    rule = "|" + "|".join("-" * (w + 1) + ":" for w in widths) + "|"
    return "\n".join([line(header), rule] + [line(r) for r in rows])


def _ok(results: pd.DataFrame) -> pd.DataFrame:
    return results[results["status"] == "ok"] if len(results) else results


def side_by_side(study: Study, results: pd.DataFrame) -> pd.DataFrame | None:
    """Our results (mean over seeds) next to the study's published values, per published row.

    Columns: the published table's ``on`` columns, then for each value column ``m``: ``m``
    (ours), ``m (label)`` (the published value) and ``Δ m %`` (relative difference).
    """
    ref = study.published
    if not ref:
        return None
    label = ref.get("label", "published data")
    on = list(ref["on"])
    refdf = pd.DataFrame(ref["rows"], columns=ref["columns"])
    values = [c for c in refdf.columns if c not in on]
    ok = _ok(results).copy()
    present = [v for v in values if v in ok.columns]
    ok[present] = ok[present].apply(pd.to_numeric, errors="coerce")  # None (e.g. never settled)
    ours = (ok.groupby(on, sort=False)[present].mean() if len(ok) and present
            else pd.DataFrame(columns=on + present).set_index(on))
    merged = refdf.merge(ours.reset_index(), on=on, how="left", suffixes=(f" ({label})", ""))
    out = merged[on].copy()
    for v in values:
        theirs = merged[f"{v} ({label})"] if v in present else refdf[v]
        mine = merged[v] if v in present else pd.Series(np.nan, index=merged.index)
        out[v] = mine
        out[f"{v} ({label})"] = theirs
        with np.errstate(divide="ignore", invalid="ignore"):
            mine_f = pd.to_numeric(mine, errors="coerce")
            theirs_f = pd.to_numeric(theirs, errors="coerce")  # "--": no published value
            rel = 100.0 * (mine_f - theirs_f) / theirs_f
        out[f"Δ {v} %"] = rel.map(lambda r: None if pd.isna(r) else f"{r:+.1f}")
    return out


def _where(study: Study, rows: pd.DataFrame, where: Mapping[str, Any] | None) -> pd.DataFrame:
    """Rows whose columns match ``where`` (see :meth:`~efuzzy.study.spec.Study.accepted`)."""
    for col, want in (where or {}).items():
        if col == "seed":
            cells = want if isinstance(want, list) else [want]
        else:
            cells = study.accepted(col, want)
        rows = rows[rows[col].isin(cells)]
    return rows


def _observed(table: pd.DataFrame, data: pd.DataFrame, index: Any, columns: Any) -> pd.DataFrame:
    """Drop the index/column combinations of a pivot that no run has (keep all-NaN ones)."""
    def keys(names: Any) -> pd.Index | None:
        if names is None:
            return None
        names = [names] if isinstance(names, str) else list(names)
        return pd.MultiIndex.from_frame(data[names]) if len(names) > 1 else pd.Index(
            data[names[0]])

    rows, cols = keys(index), keys(columns)
    table = table[table.index.isin(rows)]
    return table if cols is None else table.loc[:, table.columns.isin(cols)]


def pivot_tables(study: Study, results: pd.DataFrame) -> list[tuple[str, str, pd.DataFrame]]:
    """``(title, values, table)`` for each ``[[report.pivot]]`` and each of its value columns.

    A pivot's optional ``where`` (column -> value or list) restricts it to matching runs.
    """
    out = []
    for spec in study.pivots:
        ok = _where(study, _ok(results), spec.get("where"))
        values = spec["values"] if isinstance(spec["values"], list) else [spec["values"]]
        for value in values:
            agg = spec.get("aggfunc", "mean")
            title = spec.get("title") or f"{value} ({agg})"
            if len(values) > 1 and spec.get("title"):
                title = f"{spec['title']}: {value}"
            if value not in ok.columns or not len(ok):
                out.append((title, value, pd.DataFrame()))
                continue
            data = ok.assign(**{value: pd.to_numeric(ok[value], errors="coerce")})
            table = pd.pivot_table(data, index=spec["index"], columns=spec.get("columns"),
                                   values=value, aggfunc=agg, dropna=False, sort=False)
            table = _observed(table, data, spec["index"], spec.get("columns"))
            out.append((title, value, table))
    return out


def main_table(study: Study, results: pd.DataFrame) -> pd.DataFrame:
    """The table ``efuzzy run`` prints: side by side, else the first pivot, else the results."""
    table = side_by_side(study, results)
    if table is not None:
        return table
    pivots = pivot_tables(study, results)
    if pivots:
        return pivots[0][2].reset_index()
    skip = {"key", "error", "traceback"}
    varying = [c for c in study.config_columns if results[c].astype(str).nunique() > 1] if len(
        results) else []
    metrics = [c for c in results.columns
               if c not in skip and c not in study.config_columns and c != "seed"]
    return results[varying + ["seed"] + metrics] if len(results) else results


def summary(study: Study, results: pd.DataFrame, notes: list[str] = ()) -> str:
    """The text of ``summary.md``."""
    n_ok = int((results["status"] == "ok").sum()) if len(results) else 0
    missing = len(study.runs()) - len(results)
    lines = [f"# {study.title or study.name}", ""]
    if study.description:
        lines += [study.description.strip(), ""]
    lines += [f"Study `{study.name}`, experiment `{study.experiment}`: {len(study.runs())} runs, "
              f"{n_ok} ok, {len(results) - n_ok} failed"
              + (f", {missing} not run yet." if missing else "."), ""]
    table = side_by_side(study, results)
    if table is not None:
        ref = study.published
        source = f" ({ref['source']})" if ref.get("source") else ""
        lines += [f"## Side by side with the {ref.get('label', 'published data')}{source}", "",
                  "Our values are means over seeds; Δ is relative to the published value.", "",
                  markdown_table(table), ""]
    for title, _, pivot in pivot_tables(study, results):
        lines += [f"## {title}", ""]
        lines += [markdown_table(pivot, index=True) if len(pivot) else "(no results)", ""]
    failed = results[results["status"] != "ok"] if len(results) else results
    if len(failed):
        varying = [c for c in study.config_columns if c in failed.columns]
        lines += ["## Failed runs", "", markdown_table(
            failed[["key"] + varying + ["seed", "error"]]), ""]
    if notes:
        lines += ["## Notes", ""] + [f"- {n}" for n in notes] + [""]
    return "\n".join(lines)


# ------------------------------------------------------------------- figures
@dataclass(frozen=True)
class FigureData:
    """What a figure kind sees: the study, its result rows and its store."""

    study: Study
    results: pd.DataFrame
    store: Store

    def select(self, where: Mapping[str, Any] | None = None) -> pd.DataFrame:
        """Successful runs matching ``where`` (column -> value or list), first seed only."""
        rows = _where(self.study, _ok(self.results), where)
        rows = rows[rows["seed"] == rows["seed"].min()] if len(rows) else rows
        if not len(rows):
            raise EfuzzyError(f"no successful run matches where={dict(where or {})}")
        return rows

    def artifact(self, key: str, name: str) -> pd.DataFrame:
        table = self.store.read_artifact(key, name)
        if table is None:
            raise EfuzzyError(f"run {key} stored no {name!r} artifact (does the experiment "
                              "record history? e.g. [params] history = true)")
        return table

    def label(self, row: pd.Series, by: str | None) -> str:
        return f"{_greek(by)} = {_fmt(row[by])}" if by else str(row["key"])


def _greek(name: str) -> str:
    return {"rho": "ρ", "zeta": "ζ", "alpha": "α", "beta": "β"}.get(name, name)


def _by(data: FigureData, by: str | None) -> str | None:
    if by is not None:
        return by
    varying = [c for c in data.study.config_columns
               if c in data.results and data.results[c].astype(str).nunique() > 1]
    return varying[0] if varying else None


def _sorted(rows: pd.DataFrame, by: str | None) -> pd.DataFrame:
    return rows.sort_values(by, kind="stable") if by else rows


def _fig_phase(data: FigureData, where=None, title: str = "Phase plane of the uncontrolled map"):
    row = data.select(where).iloc[0]
    return plots.phase_portrait(data.artifact(row["key"], "trajectory"), title=title)


def _fig_granules(data: FigureData, where=None, by=None, title: str = ""):
    by = _by(data, by)
    rows = _sorted(data.select(where), by)
    panels = [(data.label(r, by), data.artifact(r["key"], "granules"),
               data.artifact(r["key"], "trajectory")) for _, r in rows.iterrows()]
    return plots.granule_partition(panels, title=title)


def _fig_rules(data: FigureData, where=None, by=None,
               title: str = "Rule-base evolution"):
    by = _by(data, by)
    rows = _sorted(data.select(where), by)
    histories = {data.label(r, by): data.artifact(r["key"], "trajectory")
                 for _, r in rows.iterrows()}
    return plots.rule_evolution(histories, title=title)


def _fig_metric(data: FigureData, x: str, y: str, hue: str | None = None, where=None,
                title: str = ""):
    rows = data.select(where) if where else _ok(data.results)
    return plots.metric_lines(rows, x, y, hue, title=title)


def _first_run(data: FigureData, where) -> tuple[str, Mapping[str, Any]]:
    """Key and experiment parameters of the first run matching ``where``."""
    key = data.select(where).iloc[0]["key"]
    return key, data.study.run(key).config["params"]


def _control_run(data: FigureData, where) -> tuple[pd.DataFrame, tuple[int, int], Any]:
    """The trajectory of the first run matching ``where``, with that run's own control window
    and settling bands."""
    key, params = _first_run(data, where)
    return data.artifact(key, "trajectory"), tuple(params["control"]), params["bands"]


def _fig_control_states(data: FigureData, where=None, title: str = "States around the "
                        "control window"):
    traj, window, bands = _control_run(data, where)
    return plots.control_states(traj, window, bands, title=title)


def _fig_control_phase(data: FigureData, where=None,
                       title: str = "Phase plane: control on, then off"):
    traj, window, _ = _control_run(data, where)
    return plots.control_phase(traj, window, title=title)


def _fig_fault(data: FigureData, where=None, title: str = "Response to a change of the plant"):
    traj, window, bands = _control_run(data, where)
    change_at = _first_run(data, where)[1]["change_at"]
    return plots.fault_response(traj, window, bands, change_at, title=title)


#: The drawing function of each figure kind of :data:`efuzzy.study.spec.FIGURES`, called as
#: ``func(data, **options)`` with the entry's options but ``kind`` and ``file``.
FIGURE_KINDS: dict[str, Callable[..., Any]] = {
    "phase-portrait": _fig_phase,
    "granules": _fig_granules,
    "rule-evolution": _fig_rules,
    "metric": _fig_metric,
    "control-states": _fig_control_states,
    "control-phase": _fig_control_phase,
    "fault-response": _fig_fault,
}


def _draw(name: str, func: Callable[[], Any], store: Store, files: list[Path],
          notes: list[str]) -> None:
    try:
        fig = func()
    except (EfuzzyError, KeyError, ValueError) as exc:
        notes.append(f"figure `{name}` not drawn: {exc}")
        return
    files.append(store.publish(name, lambda path: plots.save(fig, path)))


@dataclass(frozen=True)
class StudyResult:
    """What :func:`run_study` and :func:`report` return: the result table and the files
    written."""

    results: pd.DataFrame
    table: pd.DataFrame
    summary: str
    files: list[Path]

    @property
    def failed(self) -> int:
        return int((self.results["status"] != "ok").sum())


def write_outputs(study: Study, store: Store) -> StudyResult:
    """Write ``results.parquet``, ``results.csv``, ``summary.md`` and figures; return them."""
    results = store.load(r.key for r in study.runs())
    files = [store.publish("results.parquet", lambda p: results.to_parquet(p, index=False)),
             store.publish("results.csv", lambda p: results.to_csv(p, index=False))]
    notes: list[str] = []
    data = FigureData(study, results, store)
    for entry in study.figures:
        options = {k: v for k, v in entry.items() if k not in ("kind", "file")}
        func = FIGURE_KINDS[entry["kind"]]
        name = entry.get("file") or f"{entry['kind']}.png"
        _draw(name, lambda f=func, o=options: f(data, **o), store, files, notes)
    for i, spec in enumerate(study.pivots):
        index = spec["index"]
        if spec.get("plot", True) and isinstance(index, str):
            values = spec["values"] if isinstance(spec["values"], list) else [spec["values"]]
            for value in values:
                title = spec.get("title", "")
                title = f"{title}: {value}" if title and len(values) > 1 else title
                _draw(f"pivot{i + 1}-{value}.png",
                      lambda v=value, x=index, s=spec, t=title: _fig_metric(
                          data, x, v, s.get("columns"), where=s.get("where"), title=t),
                      store, files, notes)
    text = summary(study, results, notes)
    files.insert(2, store.publish("summary.md", lambda p: p.write_text(text)))
    return StudyResult(results, main_table(study, results), text, files)


def report(out: str | Path) -> StudyResult:
    """Rebuild every output of the study in ``out`` from its store alone (reading it only:
    a run may be writing it meanwhile)."""
    with Store(out, create=False) as store:
        return write_outputs(Study.from_store(out), store)


def run_study(
    study: Study | str | Path,
    out: str | Path,
    executor: str | Executor = "auto",
    workers: int | None = None,
    progress: str = "auto",
    on_row: Callable[[Mapping[str, Any]], None] | None = None,
    force: bool = False,
) -> StudyResult:
    """Run (or resume) a study and write its outputs under ``out``.

    Completed run keys in ``out`` are skipped, failed ones retried. Outputs: the store,
    ``results.parquet``, ``results.csv``, ``summary.md`` and the study's figures.

    Parameters
    ----------
    study : a :class:`~efuzzy.study.spec.Study` or the path of a study file.
    out : output directory (created if missing). One that holds a different study is
        refused unless ``force`` (see :meth:`~efuzzy.study.store.Store.adopt`).
    executor, workers, progress, on_row : see :func:`~efuzzy.study.runner.run_pending`.
    force : run here even if ``out`` holds another study.
    """
    if not isinstance(study, Study):
        study = Study.from_toml(study)
    with Store(out) as store:
        store.adopt(study, force)
        run_pending(study, store, executor, workers, progress, on_row)
        return write_outputs(study, store)
