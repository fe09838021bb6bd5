"""The one timing harness of the benchmarks.

Every figure a benchmark reports is timed here, the same way:

* :func:`one_thread` -- BLAS pinned to one thread (threadpoolctl) for the whole measurement,
  as in the closed loop and the study workers;
* :func:`interleaved` -- every method run on every instance in the same process, the order of
  the methods rotated instance by instance (a burst of load on a shared machine hits all of
  them alike), each a given number of times in a row, after one warm-up call;
* :class:`Timing` -- the times of one method: median, 95th percentile, best;
* :func:`speedups` -- ratios of medians against a baseline timed in the same run;
* :func:`machine_state` and :func:`header` -- what the numbers were measured on.

The module imports only the standard library (numpy, threadpoolctl and the solver stack
are imported where they are used), so that a process without efuzzy's environment --
``benchmarks/peers_efs.py`` in its numpy < 2 environment -- loads it by path and times its
runs with the same :func:`interleaved`.
"""

from __future__ import annotations

import datetime as dt
import math
import os
import platform
import statistics
import subprocess
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from threadpoolctl import threadpool_limits

__all__ = [
    "Timing", "header", "interleaved", "machine_state", "markdown_table", "ms", "one_thread",
    "speedups", "timed", "us",
]

RESULTS = Path(__file__).resolve().parent / "results"


def one_thread() -> threadpool_limits:
    """Context manager: BLAS (and OpenMP) pools limited to one thread."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(1)


def timed(fn: Callable[[], Any]) -> tuple[float, Any]:
    """``(wall seconds, result)`` of one call of ``fn``."""
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


@dataclass
class Timing:
    """The calls of one method: ``times`` (seconds, every call), ``results`` (the last
    result on each instance) and ``first`` (the warm-up call, NaN without one)."""

    times: list[float] = field(default_factory=list)
    results: list[Any] = field(default_factory=list)
    first: float = float("nan")

    @property
    def median(self) -> float:
        return float(statistics.median(self.times))

    @property
    def p95(self) -> float:
        """95th percentile, linearly interpolated between the closest ranks."""
        ranked = sorted(self.times)
        position = 0.95 * (len(ranked) - 1)
        low = math.floor(position)
        high = min(low + 1, len(ranked) - 1)
        return float(ranked[low] + (ranked[high] - ranked[low]) * (position - low))

    @property
    def best(self) -> float:
        """The smallest time (as timeit reports: a shared machine only ever adds time)."""
        return float(min(self.times))

    @property
    def n(self) -> int:
        return len(self.times)


def interleaved(
    methods: Mapping[Any, Sequence[Callable[[], Any]]],
    repeats: int | Mapping[Any, int] = 1,
    *,
    warmup: bool = True,
) -> dict[Any, Timing]:
    """Time every method on every instance, interleaved.

    Parameters
    ----------
    methods : mapping
        Method name -> one zero-argument callable per instance (the same number of instances
        for every method).
    repeats : int or mapping
        Calls in a row of each method on each instance (per method name with a mapping;
        names it lacks run once).
    warmup : bool
        Call each method once on its first instance before timing (imports, caches,
        templates); that call's time is :attr:`Timing.first`.

    Returns
    -------
    dict
        Method name -> :class:`Timing`.
    """
    names = list(methods)
    counts = {len(fns) for fns in methods.values()}
    if len(counts) != 1:
        raise ValueError(f"every method needs the same number of instances, got {counts}")
    out = {name: Timing() for name in names}
    if warmup:
        for name in names:
            out[name].first = timed(methods[name][0])[0]
    for i in range(counts.pop()):
        shift = i % len(names)
        for name in names[shift:] + names[:shift]:
            reps = repeats if isinstance(repeats, int) else repeats.get(name, 1)
            for _ in range(reps):
                t, result = timed(methods[name][i])
                out[name].times.append(t)
            out[name].results.append(result)
    return out


def speedups(timings: Mapping[Any, Timing], baseline: Any) -> dict[Any, float]:
    """Median of ``baseline`` over the median of each method (> 1: faster than it)."""
    base = timings[baseline].median
    return {name: base / t.median for name, t in timings.items()}


def machine_state() -> dict[str, Any]:
    """What the numbers were measured on (load averages are 1, 5 and 15 minutes)."""
    import clarabel
    import cvxpy
    import numpy as np
    import scipy
    from threadpoolctl import threadpool_info

    cpu = platform.processor() or "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
            cwd=Path(__file__).parent, check=False,
        ).stdout.strip()
    except OSError:
        commit = "?"
    with one_thread():
        blas = [f"{p['internal_api']} ({p['num_threads']} thread)" for p in threadpool_info()]
    return {
        "date": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "cpu": f"{cpu}, {os.cpu_count()} logical cores", "load": os.getloadavg(),
        "python": platform.python_version(), "numpy": np.__version__,
        "scipy": scipy.__version__, "clarabel": clarabel.__version__,
        "cvxpy": cvxpy.__version__, "blas": ", ".join(blas), "commit": commit,
    }


def header(title: str, command: str, seconds: float, before: Mapping[str, Any]) -> str:
    """The head of a results page: title, the command, the machine and its load."""
    after = tuple(round(v, 2) for v in os.getloadavg())
    return (
        f"# {title}\n\nGenerated by `{command}` in {seconds:.0f} s.\n\n"
        "Machine: " + "; ".join(f"{k} {v}" for k, v in before.items() if k != "load")
        + f"; load average (1, 5, 15 min) {tuple(round(v, 2) for v in before['load'])} "
        f"before, {after} after.\n"
    )


def ms(seconds: float) -> str:
    """Milliseconds with three significant digits."""
    v = 1e3 * seconds
    return f"{v:.3g}" if v < 100 else f"{v:.0f}"


def us(seconds: float) -> str:
    """Microseconds with three significant digits."""
    v = 1e6 * seconds
    return f"{v:.3g}" if v < 1000 else f"{v:.0f}"


def markdown_table(head: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A Markdown table."""
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(str(v) for v in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"
