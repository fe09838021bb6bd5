"""Designer x solver table over a fixed set of random Takagi-Sugeno models (issue 3).

For c = 1, 2, 4 active rules, 100 random rule sets each (fixed seed), every designer is run
with every available solver and the table reports: feasibility rate (the solver returned a
point), certified rate (the point passed the eigenvalue certificate and the gain check), the
worst margin among certified designs (smallest eigenvalue of ``F(y) - margin I``; the Schur
margin ``1 - rho`` for ``lqr``), the median backend time and the median wall time of the
whole ``design()`` call.

Two model families, one table each:

``henon`` (with the paper's input bound ``zeta = 1.5``, eq. (LMIxxxx))
    perturbed local linearisations of the Henon map, eq. (hen2), as SS-FBeM learns them: rule
    ``i`` is linearised at ``x1^i``, the ``c`` active rules' points within one granule (0.3)
    of each other, ``A^i = [[-2.8 x1^i, 1], [0.3, 0]] + N(0, 0.1^2)``,
    ``a0^i = [1 + 1.4 (x1^i)^2, 0] + N(0, 0.05^2)``, ``B = e1``, the design state near the
    rules' points.
``generic`` (no input LMIs, ``zeta = None``)
    unrelated rules, ``A^i`` with independent entries ``U(-1.2, 1.2)``, ``B = e1``, ``a0``
    ``U(-0.5, 0.5)``: where the designers' conservatism differs (and some pairs are not
    stabilisable at all).

Run (BLAS pinned to one thread)::

    python benchmarks/lmi_table.py                # writes benchmarks/results/lmi_table.md
    python benchmarks/lmi_table.py --models 20    # a quick look
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

import efuzzy
from efuzzy.testing.checks_designer import rule_base

DESIGNERS = ["fuzzy-lyapunov", "feng-relaxed", "common-p", "lqr"]
SOLVERS = ["clarabel-direct", "clarabel", "scs", "mosek"]
COUNTS = (1, 2, 4)
#: model family -> input bound of the LMI designers
FAMILIES = ("henon", "generic")
ZETA = {"henon": 1.5, "generic": None}


def models(c: int, count: int, seed: int, family: str):
    """``count`` random ``(rule_base, x)`` pairs with ``c`` rules (see the module doc)."""
    rng = np.random.default_rng([seed, c, FAMILIES.index(family)])
    out = []
    for _ in range(count):
        if family == "generic":
            A = rng.uniform(-1.2, 1.2, (c, 2, 2))
            a0 = rng.uniform(-0.5, 0.5, (c, 2))
            out.append((rule_base(A, np.array([[1.0], [0.0]]), a0), rng.uniform(-0.5, 0.5, 2)))
            continue
        x1c = rng.uniform(-1.2, 1.2)
        x1 = x1c + rng.uniform(-0.15, 0.15, c)
        A = np.zeros((c, 2, 2))
        A[:, 0, 0], A[:, 0, 1], A[:, 1, 0] = -2.8 * x1, 1.0, 0.3
        A += 0.1 * rng.standard_normal((c, 2, 2))
        a0 = np.stack([1.0 + 1.4 * x1**2, np.zeros(c)], axis=1)
        a0 += 0.05 * rng.standard_normal((c, 2))
        centers = np.stack([x1, 0.3 * x1], axis=1)
        rb = rule_base(A, np.array([[1.0], [0.0]]), a0, centers, width=0.3)
        x = np.array([x1c, 0.3 * x1c]) + rng.uniform(-0.05, 0.05, 2)
        out.append((rb, x))
    return out


def run(count: int, seed: int, family: str) -> list[dict]:
    rows, zeta = [], ZETA[family]
    for c in COUNTS:
        cases = models(c, count, seed, family)
        for dname in DESIGNERS:
            designer = efuzzy.make("designer", dname)
            if designer.needs_solver:
                designer = designer.clone(zeta=zeta)
            solvers = ["dlqr"] if not designer.needs_solver else [
                s for s in SOLVERS if efuzzy.get("solver", s).available()
            ]
            for sname in solvers:
                solver = None if sname == "dlqr" else efuzzy.make("solver", sname)
                feasible = certified = 0
                margins, solve_t, wall_t = [], [], []
                for rb, x in cases:
                    t0 = time.perf_counter()
                    d = designer.design(rb, x, np.arange(c), solver)
                    wall_t.append(time.perf_counter() - t0)
                    solve_t.append(d.solve_time)
                    feasible += d.status.has_solution
                    certified += d.certified
                    if d.certified:
                        margins.append(d.margin)
                rows.append({
                    "c": c, "designer": dname, "solver": sname,
                    "feasible": feasible / count, "certified": certified / count,
                    "worst_margin": min(margins) if margins else float("nan"),
                    "median_solve_ms": 1e3 * float(np.median(solve_t)),
                    "median_design_ms": 1e3 * float(np.median(wall_t)),
                })
                print(family, rows[-1], flush=True)
    return rows


def markdown(rows: list[dict], count: int, seed: int, family: str) -> str:
    head = (
        f"**{family}**: {count} random TS models per rule count (seed {seed}), "
        f"zeta = {ZETA[family]}, margin 1e-6; times in ms (median).\n\n"
        "| c | designer | solver | feasible | certified | worst margin | solve | design() |\n"
        "|---|---|---|---|---|---|---|---|\n"
    )
    lines = [
        f"| {r['c']} | {r['designer']} | {r['solver']} | {r['feasible']:.0%} | "
        f"{r['certified']:.0%} | {r['worst_margin']:.2e} | {r['median_solve_ms']:.2f} | "
        f"{r['median_design_ms']:.2f} |"
        for r in rows
    ]
    return head + "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", type=int, default=100)
    parser.add_argument("--seed", type=int, default=2021)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/lmi_table.md"))
    args = parser.parse_args()
    parts = []
    with threadpool_limits(1):
        for family in FAMILIES:
            parts.append(markdown(run(args.models, args.seed, family), args.models, args.seed,
                                  family))
    text = "\n".join(parts)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
