"""Saving and loading a controller, and the frozen policy's cost: the figures of
``docs/real-systems.md`` (Saving and restoring).

Run (from the repository root)::

    python -m benchmarks.state_io            # prints a markdown table
    python -m benchmarks.state_io --rho 0.1  # a larger rule base

The controller is the paper's Henon loop (SS-FBeM, fuzzy-lyapunov, control on from k = 500),
saved at k = 600. Timings are medians over repetitions, BLAS pinned to one thread; the
cold start is a fresh interpreter running ``import efuzzy; efuzzy.load_policy(path)``.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

import efuzzy
from efuzzy.plants import Henon


def _median_seconds(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rho", type=float, default=0.3)
    parser.add_argument("--repeat", type=int, default=20)
    parser.add_argument("--calls", type=int, default=20_000)
    args = parser.parse_args(argv)
    with threadpool_limits(1), tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "state"
        ctl = efuzzy.OnlineController(efuzzy.make("learner", "ss-fbem", rho=args.rho),
                                      "fuzzy-lyapunov")
        plant, x = Henon(), Henon().x0
        for k in range(600):
            x = plant.step(k, x, ctl.step(x, control=k >= 500))
        save = _median_seconds(lambda: ctl.save(path), args.repeat)
        load = _median_seconds(lambda: efuzzy.OnlineController.load(path), args.repeat)
        policy = efuzzy.load_policy(path)
        load_policy = _median_seconds(lambda: efuzzy.load_policy(path), args.repeat)
        states = np.random.default_rng(0).uniform(-1.3, 1.3, (args.calls, 2))
        calls = []
        for y in states:
            t0 = time.perf_counter()
            policy(y)
            calls.append(time.perf_counter() - t0)
        cold = _median_seconds(lambda: subprocess.run(
            [sys.executable, "-c", f"import efuzzy; efuzzy.load_policy({str(path)!r})"],
            check=True), max(3, args.repeat // 4))
        sizes = {p.name.split("-")[0]: p.stat().st_size for p in path.iterdir()}
    calls_us = np.array(calls) * 1e6
    rows = [
        ("rules (with certified gains)", f"{ctl.learner.n_rules} ({int(policy.certified.sum())})"),
        ("state.json / arrays npz", f"{sizes['state.json'] / 1e3:.1f} kB / "
                                    f"{sizes['arrays'] / 1e3:.1f} kB"),
        ("ctl.save(path)", f"{save * 1e3:.2f} ms"),
        ("OnlineController.load(path)", f"{load * 1e3:.2f} ms"),
        ("efuzzy.load_policy(path)", f"{load_policy * 1e3:.2f} ms"),
        ("policy(y), median / p99", f"{np.median(calls_us):.1f} us / "
                                    f"{np.percentile(calls_us, 99):.1f} us"),
        ("fresh process: import efuzzy + load_policy", f"{cold * 1e3:.0f} ms"),
    ]
    print("| quantity | value |\n| --- | --- |")
    for name, value in rows:
        print(f"| {name} | {value} |")


if __name__ == "__main__":
    main()
