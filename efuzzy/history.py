"""The per-step history of a loop: one row per step, kept in memory and/or streamed to disk.

Every driver of the loop (:func:`efuzzy.simulate`, :func:`efuzzy.prediction.predict_stream`,
:class:`efuzzy.OnlineController` in the user's own loop) records the same columns
(:func:`columns`):

``k``
    the step.
``x1..xn``
    the state ``x(k)`` (the plant's true state in a simulated loop, the measurement in the
    user's loop unless told otherwise).
``u1..um``, ``u_lin1..u_linm``
    the commanded input ``u(k)`` (inside the input limits) and its linear part
    ``sum_i mu^ir K^i x(k)``, eq. (controlest).
``rules``, ``active``
    the learner's rule count after learning the transition into ``x(k)`` (the rules the
    step's design, control and prediction use) and the rules active at ``x(k)``.
``design``, ``design_message``, ``margin``, ``solve_time``, ``input_bound``
    what the controller did about design (``off`` outside the control window, ``skipped``
    for a rejected measurement, else the :class:`~efuzzy.controller.StepDesign` status), why a
    design failed, the certificate margin, the solver's seconds, and whether the input bound
    of eq. (LMIxxxx) is certified.
``skipped``
    the measurement of ``x(k)`` was rejected (``on_invalid="skip"``).
``xhat1..xhatn``
    the a-priori one-step estimate of ``x(k+1)``, eq. (outest) (NaN where none was made).
``r1..rn``
    the reference ``r(k)``, only when the loop follows one.
``saturated``, ``deadline_missed``
    the law's input left the input limits and was clipped; the design overran the deadline
    (its result was discarded).
``detections``, ``detection_rules``, ``detection_statistic``
    the abrupt changes the learner detected in the transition it learnt at this step
    (``learner.changes``, :mod:`efuzzy.change`): how many rules fired, their indices
    (space-separated, ``""`` without a detection) and the largest test statistic (NaN
    without a detection).

A history is written in chunks of ``chunk_rows`` rows. The last row stays in memory until
the next one arrives, so a driver can :meth:`History.retract` it (a simulated step whose
plant update diverged is not part of the run).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ._validation import check_int
from .errors import ValidationError

__all__ = ["History", "HISTORY_SUFFIXES", "columns", "history_target"]

#: File suffixes a streamed history can be written as.
HISTORY_SUFFIXES = (".parquet", ".csv")


def columns(n: int, m: int, reference: bool = False) -> list[str]:
    """The column names of a history with ``n`` states and ``m`` inputs, in order."""
    names = ["k"] + [f"x{j + 1}" for j in range(n)] + [f"u{j + 1}" for j in range(m)]
    names += [f"u_lin{j + 1}" for j in range(m)]
    names += ["rules", "active", "design", "design_message", "margin", "solve_time",
              "input_bound", "skipped"]
    names += [f"xhat{j + 1}" for j in range(n)]
    if reference:
        names += [f"r{j + 1}" for j in range(n)]
    return names + ["saturated", "deadline_missed", "detections", "detection_rules",
                    "detection_statistic"]


def history_target(history: Any) -> Path | None | bool:
    """``False`` (no history), ``None`` (in memory) or the file to stream to, validated."""
    if history is True or history is False:
        return None if history else False
    if not isinstance(history, (str, os.PathLike)):
        raise ValidationError(
            f"history must be True, False or a file path ending in "
            f"{' or '.join(HISTORY_SUFFIXES)}, got {history!r}"
        )
    path = Path(history)
    if path.suffix not in HISTORY_SUFFIXES:
        raise ValidationError(
            f"history must be a file path ending in {' or '.join(HISTORY_SUFFIXES)}, got "
            f"{str(path)!r}"
        )
    if not path.parent.is_dir():
        raise ValidationError(
            f"history: the directory of {str(path)!r} does not exist; create it first"
        )
    return path


def _frame(rows: list[Mapping[str, Any]], n: int, m: int, reference: bool) -> pd.DataFrame:
    """The rows as a typed frame (vectorised per column; element for element the values the
    rows hold)."""
    steps = len(rows)
    X = np.array([r["x"] for r in rows]).reshape(steps, n)
    U = np.array([r["u"] for r in rows]).reshape(steps, m)
    UL = np.array([r["u_linear"] for r in rows]).reshape(steps, m)
    est = np.full((steps, n), np.nan)
    made = [i for i, r in enumerate(rows) if r["xhat"] is not None]
    if made:
        est[made] = np.array([rows[i]["xhat"] for i in made]).reshape(len(made), n)
    cols: dict[str, Any] = {"k": np.array([r["k"] for r in rows], dtype=np.int64)}
    cols.update({f"x{j + 1}": X[:, j] for j in range(n)})
    cols.update({f"u{j + 1}": U[:, j] for j in range(m)})
    cols.update({f"u_lin{j + 1}": UL[:, j] for j in range(m)})
    cols["rules"] = np.array([r["rules"] for r in rows], dtype=np.int64)
    cols["active"] = np.array([r["active"] for r in rows], dtype=np.int64)
    designs = [r["design"] for r in rows]
    cols["design"] = [d.status if d is not None else "skipped" if r["skipped"] else "off"
                      for d, r in zip(designs, rows, strict=True)]
    cols["design_message"] = [d.message if d is not None else "" for d in designs]
    cols["margin"] = np.array([d.margin if d is not None else np.nan for d in designs], float)
    cols["solve_time"] = np.array([d.solve_time if d is not None else 0.0 for d in designs],
                                  float)
    cols["input_bound"] = np.array([d is not None and bool(d.input_bound) for d in designs],
                                   bool)
    cols["skipped"] = np.array([r["skipped"] for r in rows], bool)
    cols.update({f"xhat{j + 1}": est[:, j] for j in range(n)})
    if reference:
        R = np.array([r["r"] for r in rows]).reshape(steps, n)
        cols.update({f"r{j + 1}": R[:, j] for j in range(n)})
    cols["saturated"] = np.array([r["saturated"] for r in rows], bool)
    cols["deadline_missed"] = np.array([d is not None and d.deadline_missed for d in designs],
                                       bool)
    changes = [r["changes"] for r in rows]
    cols["detections"] = np.array([len(c) for c in changes], dtype=np.int64)
    cols["detection_rules"] = [" ".join(str(e.rule) for e in c) for c in changes]
    cols["detection_statistic"] = np.array(
        [max((e.statistic for e in c), default=np.nan) for c in changes], float)
    return pd.DataFrame(cols)


class History:
    """The per-step table of a loop (see the module docstring for the columns).

    Parameters
    ----------
    n, m : numbers of states and inputs.
    reference : whether rows carry the reference ``r(k)`` (columns ``r1..rn``).
    target : a ``.parquet`` or ``.csv`` file to stream the rows to, or None. An existing
        file is replaced when the first chunk is written (or at :meth:`close`), not before.
    keep : keep the rows in memory too (:meth:`frame`).
    chunk_rows : rows per chunk: rows are turned into a typed table (and written to
        ``target``) ``chunk_rows`` at a time.
    """

    def __init__(self, n: int, m: int, *, reference: bool = False, target: Any = None,
                 keep: bool = True, chunk_rows: int = 65_536) -> None:
        self.n, self.m = check_int("n", n, 1), check_int("m", m, 1)
        self.reference = bool(reference)
        self.target = None if target is None else history_target(target)
        self.keep = bool(keep)
        self.chunk_rows = check_int("chunk_rows", chunk_rows, 1)
        self.rows = 0
        self._pending: list[Mapping[str, Any]] = []
        self._chunks: list[pd.DataFrame] = []
        self._writer: Any = None
        self._closed = False

    @property
    def columns(self) -> list[str]:
        return columns(self.n, self.m, self.reference)

    def add(self, row: Mapping[str, Any]) -> None:
        """Append one step's row (the previous row becomes final)."""
        if self._closed:
            raise ValidationError("the history is closed: no row can be added")
        if len(self._pending) > self.chunk_rows:
            self._write(self._pending[:-1])
            self._pending = self._pending[-1:]
        self._pending.append(row)
        self.rows += 1

    def retract(self) -> None:
        """Remove the last row added (it is never written)."""
        if not self._pending:
            raise ValidationError("no row to retract")
        self._pending.pop()
        self.rows -= 1

    def _write(self, rows: list[Mapping[str, Any]]) -> None:
        if not rows:
            return
        frame = _frame(rows, self.n, self.m, self.reference)
        if self.keep:
            self._chunks.append(frame)
        if self.target is None:
            return
        if self.target.suffix == ".csv":
            first = self._writer is None  # the first chunk replaces an old file
            frame.to_csv(self.target, mode="w" if first else "a", header=first, index=False)
            self._writer = True
        else:
            import pyarrow as pa
            import pyarrow.parquet as pq

            table = pa.Table.from_pandas(frame, preserve_index=False)
            if self._writer is None:
                self._writer = pq.ParquetWriter(self.target, table.schema)
            self._writer.write_table(table)

    def frame(self) -> pd.DataFrame:
        """The rows kept in memory, as a DataFrame (every row when ``keep``)."""
        if not self.keep:
            raise ValidationError(
                "this history keeps no rows in memory (keep=False): read its file instead")
        parts = self._chunks + ([_frame(self._pending, self.n, self.m, self.reference)]
                                if self._pending or not self._chunks else [])
        return parts[0] if len(parts) == 1 else pd.concat(parts, ignore_index=True)

    @property
    def closed(self) -> bool:
        """Whether the file was closed (no row can be added); never for a history without
        a file."""
        return self._closed

    def close(self) -> None:
        """Write what is left and close the file (idempotent). A history without a file
        stays open: rows can still be added."""
        if self._closed:
            return
        if self.target is not None:
            self._write(self._pending)
            if self.keep:  # the rows just written are in the last chunk
                self._pending = []
            if self._writer is None:  # no row at all: still leave a readable file
                self._write_empty()
            elif self._writer is not True:
                self._writer.close()
            self._closed = True
        if self.keep and self._pending:
            self._chunks.append(_frame(self._pending, self.n, self.m, self.reference))
            self._pending = []

    def _write_empty(self) -> None:
        frame = _frame([], self.n, self.m, self.reference)
        if self.target.suffix == ".csv":
            frame.to_csv(self.target, index=False)
        else:
            frame.to_parquet(self.target, index=False)
