"""Learning from a recorded log: the one-step prediction protocol of Table 1 on a table.

A log is a Parquet or CSV table with the columns ``k, x1..xn, u1..um``: one row per sample,
``x(k)`` the measured state and ``u(k)`` the input applied after it. Other columns are
ignored, so the log an efuzzy loop writes (:mod:`efuzzy.history`) can be read as it is.

:func:`learn_log` (``efuzzy learn LOG``) runs on it what :func:`efuzzy.prediction.predict_stream`
runs on a simulated plant (section 4.2): a fresh learner sees the rows in order and, at each
row ``k``, learns the transition ``(x(k-1), u(k-1), x(k))`` and only then predicts
``x~(k+1)`` from ``(x(k), u(k))``, a priori (eq. (outest)). The error is eq. (rmsee), the
mean of ``||x(k+1) - x~(k+1)||`` over the predictions made from every row but the first,
summed in row order. A log of ``k_f + 2`` rows of an uncontrolled plant gives exactly the
``rules`` and ``rmse`` of ``predict_stream`` over ``k_f`` steps.

Rows that cannot be used -- a missing or non-finite value, a cell that is not a number, a
``k`` that is not an integer, not above the previous row's (unsorted or duplicated), or that
skips steps (missing rows) -- follow ``on_invalid``: ``"raise"`` refuses the log before
anything is learnt, naming the first such row and counting the others; ``"skip"`` leaves
them out and counts them, and no transition or prediction spans a left-out row or a gap.
A transition the learner itself refuses (a sample too large for a finite update) raises,
saying how many transitions had been learnt, or with ``"skip"`` is left out and counted.
A missing column is always an error.

With ``out``, the results are written to a directory, each file atomically (a temporary
file, then ``os.replace``) and only after the whole log was learnt, so an error leaves
nothing half-written: ``state/`` (the saved controller, :mod:`efuzzy.persist`, which
:meth:`efuzzy.OnlineController.load` starts from), ``metrics.json`` (with the SHA-256 of the
state it describes) and ``metrics.md``, and for a learner with box granules
``granules.csv``, ``granules.png`` (Fig. 3) and ``rules.png`` (Fig. 4).
"""

from __future__ import annotations

import json
import math
import os
import re
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ._validation import _short, as_vector, check_choice
from .errors import ValidationError
from .learner import Learner
from .memberships import BoxGranules
from .online import ON_INVALID, OnlineController
from .prediction import granule_table
from .registry import make
from .state import STATE_FILE
from .types import RuleBase

__all__ = ["LogResult", "learn_log", "read_log", "LOG_SUFFIXES"]

#: File suffixes a log can be read from.
LOG_SUFFIXES = (".parquet", ".csv")
_STATE_COLUMN = re.compile(r"x(\d+)")
_INPUT_COLUMN = re.compile(r"u(\d+)")


@dataclass(frozen=True)
class LogResult:
    """Outcome of :func:`learn_log`.

    Attributes
    ----------
    metrics : ``rules`` and ``rmse`` (eq. (rmsee)) as in Table 1, and the counts ``rows``
        (in the log), ``skipped`` (rows left out), ``missing`` (steps absent from the log:
        gaps in ``k``), ``transitions`` (learnt), ``rejected``
        (transitions the learner refused, with ``on_invalid="skip"``) and ``predictions``
        (scored).
    controller : the :class:`~efuzzy.online.OnlineController` holding the learnt learner
        (what ``out/state`` holds), at the step after the log's last row.
    rule_base : the learner's snapshot after the last row.
    rules : (rows,) the learner's rule count after each row (-1 for a row left out).
    files : the files written (with ``out``).
    """

    metrics: dict[str, Any]
    controller: OnlineController
    rule_base: RuleBase
    rules: np.ndarray
    files: list[Path] = field(default_factory=list)


def read_log(log: str | os.PathLike | pd.DataFrame) -> pd.DataFrame:
    """The log as a DataFrame (from a ``.parquet`` or ``.csv`` file, or as given).

    Raises
    ------
    ValidationError
        A missing file, another suffix, or a file that cannot be read as a table.
    """
    if isinstance(log, pd.DataFrame):
        return log
    if not isinstance(log, (str, os.PathLike)):
        raise ValidationError(f"log must be a .parquet or .csv path or a DataFrame, got "
                              f"{_short(log)}")
    path = Path(log)
    if path.suffix not in LOG_SUFFIXES:
        raise ValidationError(f"log must be a file ending in {' or '.join(LOG_SUFFIXES)}, got "
                              f"{str(path)!r}")
    if not path.is_file():
        raise ValidationError(f"log {str(path)!r} does not exist (or is not a file)")
    try:
        return pd.read_parquet(path) if path.suffix == ".parquet" else pd.read_csv(path)
    except Exception as exc:  # noqa: BLE001 - any reader failure: the file is not a table
        raise ValidationError(f"log {str(path)!r} cannot be read as a "
                              f"{path.suffix[1:]} table: {type(exc).__name__}: {exc}") from None


def _columns(frame: pd.DataFrame, pattern: re.Pattern, letter: str, what: str) -> list[str]:
    """``letter1..letterN`` of the frame, which must be numbered from 1 without a gap."""
    found = sorted(int(match[1]) for c in frame.columns
                   if (match := pattern.fullmatch(str(c))))
    if not found:
        raise ValidationError(
            f"the log has no {what} column {letter}1: a log has the columns k, x1..xn, "
            f"u1..um (an unforced system: add a column u1 of zeros); found "
            f"{', '.join(map(str, frame.columns)) or 'none'}")
    missing = sorted(set(range(1, found[-1] + 1)) - set(found))
    if missing:
        raise ValidationError(f"the log has {letter}{found[-1]} but no column "
                              f"{', '.join(f'{letter}{i}' for i in missing)}")
    return [f"{letter}{i}" for i in range(1, found[-1] + 1)]


def _numeric(frame: pd.DataFrame, column: str) -> tuple[np.ndarray, np.ndarray]:
    """The column as floats and a mask of the cells that are not numbers."""
    raw = frame[column]
    values = pd.to_numeric(raw, errors="coerce").to_numpy(dtype=float)
    return values, np.isnan(values) & raw.notna().to_numpy()


def _problems(frame: pd.DataFrame, xs: list[str], us: list[str]
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[tuple[int, str]],
                         list[tuple[int, str]], int]:
    """``(k, X, U, unusable, gaps, missing)``: the numbers, ``(row, reason)`` per unusable
    row and per row that follows missing rows (a gap in ``k``), and the number of missing
    rows."""
    if "k" not in frame.columns:
        raise ValidationError(f"the log has no column k: a log has the columns k, x1..xn, "
                              f"u1..um; found {', '.join(map(str, frame.columns))}")
    cells = {c: frame[c].tolist() for c in ["k", *xs, *us]}
    k, k_bad = _numeric(frame, "k")
    reasons: dict[int, str] = {}
    for i in np.flatnonzero(k_bad):
        reasons[int(i)] = f"k is not a number ({cells['k'][i]!r})"
    for i in np.flatnonzero(~k_bad & ~(np.isfinite(k) & (k == np.round(k)))):
        reasons[int(i)] = f"k is not an integer ({float(k[i])!r})"
    gaps, last, missing = [], None, 0
    for i in range(len(frame)):  # order and gaps, among the rows with an integer k
        if i in reasons:
            continue
        if last is not None and k[i] <= k[last]:
            what = "duplicated" if k[i] == k[last] else "out of order"
            reasons[i] = (f"k = {int(k[i])} is {what}: an earlier row has k = {int(k[last])} "
                          "(rows must be sorted by k, without duplicates)")
            continue
        if last is not None and k[i] > k[last] + 1:
            absent = (f"row k = {int(k[last]) + 1} is" if k[i] == k[last] + 2 else
                      f"rows k = {int(k[last]) + 1}..{int(k[i]) - 1} are")
            gaps.append((i, f"{absent} missing (k jumps from {int(k[last])} to {int(k[i])})"))
            missing += int(k[i] - k[last]) - 1
        last = i
    data = {}
    for column in xs + us:
        values, bad = _numeric(frame, column)
        for i in np.flatnonzero(bad):
            reasons.setdefault(int(i), f"{column} is not a number ({cells[column][i]!r})")
        for i in np.flatnonzero(~bad & ~np.isfinite(values)):
            reasons.setdefault(int(i), f"{column} is missing or not finite "
                                       f"({float(values[i])!r})")
        data[column] = values
    X = np.column_stack([data[c] for c in xs])
    U = np.column_stack([data[c] for c in us])
    return k, X, U, sorted(reasons.items()), gaps, missing


def _refuse(problems: list[tuple[int, str]], k: list[Any]) -> ValidationError:
    shown = "; ".join(f"log row {row} (counting from 0; k = {k[row]!r}): {reason}"
                      for row, reason in problems[:3])
    more = f" (and {len(problems) - 3} more)" if len(problems) > 3 else ""
    return ValidationError(
        f"{shown}{more}; nothing was learnt. Pass on_invalid='skip' (--on-invalid skip) to "
        "leave such rows out")


def learn_log(
    log: str | os.PathLike | pd.DataFrame,
    learner: Any = "ss-fbem",
    params: Mapping[str, Any] | None = None,
    *,
    out: str | os.PathLike | None = None,
    on_invalid: str = "raise",
    setpoint: Any = None,
    designer: Any = None,
    solver: Any = None,
    input_limits: Any = None,
    figures: bool = True,
) -> LogResult:
    """Learn from a recorded log by the one-step prediction protocol (module docstring).

    Parameters
    ----------
    log : a ``.parquet`` or ``.csv`` file, or a DataFrame, with columns ``k, x1..xn,
        u1..um``.
    learner : registry name or class of the learner (made fresh with ``params``).
    params : the learner's constructor parameters.
    out : directory to write the state, metrics and figures to (created if missing), or
        None to write nothing.
    on_invalid : {"raise", "skip"}
        What an unusable row does (module docstring).
    setpoint : equilibrium ``x*``: the learner learns ``e = x - x*``, as the
        :class:`~efuzzy.online.OnlineController` it is saved in (default: the origin).
    designer, solver, input_limits : what the saved controller designs with (None: a
        learn-only state; :meth:`~efuzzy.OnlineController.load` can add a designer).
    figures : draw the granule figures (for a learner with box granules and ``n >= 2``).

    Returns
    -------
    LogResult

    Raises
    ------
    ValidationError
        A log that cannot be read, a missing column, an unusable row with
        ``on_invalid="raise"``, a transition the learner refuses, bad parameters. Nothing
        is written to ``out`` then.
    """
    on_invalid = check_choice("on_invalid", on_invalid, ON_INVALID)
    if isinstance(learner, Learner):
        raise ValidationError("learner must be a registry name or a class: learn_log makes a "
                              "fresh learner with params")
    model = make("learner", learner, **dict(params or {}))
    frame = read_log(log)
    xs = _columns(frame, _STATE_COLUMN, "x", "state")
    us = _columns(frame, _INPUT_COLUMN, "u", "input")
    k, X, U, problems, gaps, missing = _problems(frame, xs, us)
    if on_invalid == "raise" and (problems or gaps):
        raise _refuse(sorted(problems + gaps), frame["k"].tolist())
    used = np.ones(len(frame), dtype=bool)
    used[[row for row, _ in problems]] = False
    n, m = len(xs), len(us)
    origin = np.zeros(n) if setpoint is None else as_vector("setpoint", setpoint, n)
    ctl = OnlineController(model, designer, solver, setpoint=setpoint, input_limits=input_limits,
                           on_invalid=on_invalid, n_states=n, n_inputs=m, history=False)
    E = X - origin
    rules = np.full(len(frame), -1, dtype=np.int64)
    total, scored, learnt, rejected = 0.0, 0, 0, 0
    rows = np.flatnonzero(used)
    follows = np.zeros(len(frame), dtype=bool)  # the row is the step after the previous used
    follows[rows[1:]] = k[rows[1:]] == k[rows[:-1]] + 1
    for pos, row in enumerate(rows):
        if follows[row]:
            prev = rows[pos - 1]
            try:
                model.learn_one(E[prev], U[prev], E[row])
                learnt += 1
            except ValidationError as exc:
                if on_invalid == "raise":
                    raise ValidationError(
                        f"log row {row} (counting from 0; k = {int(k[row])}): the learner "
                        f"refused the transition into it: {exc}. It had learnt {learnt} "
                        "transitions from the rows before; nothing was written") from None
                rejected += 1
        rules[row] = model.n_rules
        nxt = rows[pos + 1] if pos + 1 < rows.size else None
        if pos and nxt is not None and follows[nxt]:
            estimate = model.predict_one(E[row], U[row])
            if estimate is not None:  # eq. (rmsee), summed in row order
                total += float(np.linalg.norm(X[nxt] - (estimate + origin)))
                scored += 1
    if rows.size:  # the controller goes on at the step after the last row
        ctl.k = max(int(k[rows[-1]]) + 1, 0)
    metrics: dict[str, Any] = {
        "rules": int(model.n_rules), "rmse": total / scored if scored else math.nan,
        "rows": len(frame), "skipped": int(len(frame) - rows.size),
        "missing": missing, "transitions": learnt,
        "rejected": rejected, "predictions": scored}
    result = LogResult(metrics, ctl, model.rule_base(), rules)
    if out is not None:
        result.files.extend(_write(Path(out), result, E, frame, log, figures))
    return result


def _replace(path: Path, write: Any) -> Path:
    """Write a file through a temporary sibling and ``os.replace`` (never half-written)."""
    fd, temp = tempfile.mkstemp(prefix=f".tmp-{os.getpid()}-", suffix=path.suffix,
                                dir=path.parent)
    os.close(fd)
    try:
        write(Path(temp))
        os.replace(temp, path)
    finally:
        Path(temp).unlink(missing_ok=True)
    return path


def _markdown(metrics: Mapping[str, Any], learner: str) -> str:
    rmse = metrics["rmse"]
    lines = [f"# Learnt from a log: {learner}", "", "| metric | value |", "| --- | --- |"]
    lines += [f"| {key} | {value:.6g} |" if isinstance(value, float) else f"| {key} | {value} |"
              for key, value in metrics.items() if not isinstance(value, (dict, list))]
    lines += ["", f"rmse is eq. (rmsee) over {metrics['predictions']} one-step predictions"
              + ("" if math.isfinite(rmse) else " (none could be scored)") + "."]
    return "\n".join(lines) + "\n"


def _write(out: Path, result: LogResult, E: np.ndarray, frame: pd.DataFrame, log: Any,
           figures: bool) -> list[Path]:
    if out.exists() and not out.is_dir():
        raise ValidationError(f"out {str(out)!r} is a file; give a directory")
    out.mkdir(parents=True, exist_ok=True)
    files = []
    rb, ctl = result.rule_base, result.controller
    used = result.rules >= 0
    if isinstance(rb.membership, BoxGranules):
        table = granule_table(rb)
        files.append(_replace(out / "granules.csv", lambda p: table.to_csv(p, index=False)))
        if figures and rb.n_states >= 2:
            from . import plots

            states = E[used]
            panel = plots.granule_partition([("log", table, states)],
                                            title="Granules learnt from the log")
            files.append(_replace(out / "granules.png", lambda p: plots.save(panel, p)))
            history = pd.DataFrame({"k": frame["k"].to_numpy()[used],
                                    "rules": result.rules[used]})
            evolution = plots.rule_evolution({"log": history})
            files.append(_replace(out / "rules.png", lambda p: plots.save(evolution, p)))
    state = ctl.save(out / "state")
    manifest = json.loads((state / STATE_FILE).read_text())
    files.append(state)
    learner = manifest["config"]["learner"]
    record = {"metrics": {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                          for k, v in result.metrics.items()},
              "learner": {"name": learner["name"], "params": learner["params"]},
              "log": str(log) if not isinstance(log, pd.DataFrame) else None,
              "state": {"path": "state", "sha256": manifest["integrity"]["sha256"]}}
    text = json.dumps(record, indent=1, allow_nan=False) + "\n"
    files.append(_replace(out / "metrics.json", lambda p: p.write_text(text)))
    name = learner["name"] or learner["class"]
    files.append(_replace(out / "metrics.md",
                          lambda p: p.write_text(_markdown(result.metrics, name))))
    return files
