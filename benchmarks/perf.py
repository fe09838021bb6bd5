"""Per-step cost of efuzzy's default paths against their baselines, in one process.

Every figure of ``docs/performance.md`` comes from one run of this script, timed by
:mod:`benchmarks.harness`: the same process, the same problem instances for every method,
BLAS pinned to one thread, methods interleaved instance by instance, medians and 95th
percentiles, ratios against the cvxpy-rebuild baseline.

Run (from the repository root)::

    python -m benchmarks.perf              # all: benchmarks/results/perf.md, perf_growth.png
    python -m benchmarks.perf --quick      # fewer instances and repetitions (a look only)
    python -m benchmarks.perf design loop  # some sections (written to perf_design_loop.md)

Sections:

``design``
    One ``design()`` call: the default path (``fuzzy-lyapunov`` / ``common-p`` with the
    default ``clarabel-direct``), cvxpy rebuilt every call (``solver="clarabel"``), cvxpy with
    DPP parameters built once (``dpp=True``), a naive cvxpy port (one ``cp.Variable`` per
    ``X^i``/``Q^j``, ``cp.bmat`` blocks, what a YALMIP transcription looks like), the direct
    backend alone on the prebuilt problem, and a fresh raw ``clarabel`` setup + solve of the
    same matrices (the floor). Fuzzy-Lyapunov with c = 1, 2, 4, 8 active rules (zeta = 1.5),
    common-P with c = 8, 30, 60 rules (zeta = None); perturbed Henon linearisations
    (:mod:`benchmarks.cases`, family ``henon``).
``loop``
    The full 600-step Henon closed loop of Fig. 5 (rho = 0.2, zeta = 1.5, control on
    500 <= k < 600) with each solver and lever, and the same loop controlled on
    100 <= k < 600 (500 designs) with the main baselines; settling steps and certified
    fractions side by side.
``levers``
    Behaviour of the levers below the floor on every configuration of ``studies/table2.toml``
    and ``studies/robustness.toml``: settling steps and certified fractions against the
    default, solver time.
``learner``
    ``learn_one`` alone: the Henon stream at rho = 0.1 (~60 rules), then fixed rule counts
    10 ... 1,000 in 2-D and state dimensions 2 ... 20 at 60 rules; samples/s and cost per
    sample with a linear fit in the rule count.
``growth``
    Default design time against active rules and state dimension (table and the PNG).
``breakdown``
    Where the time goes in one design (stage by stage) and in one loop step.
``latency``
    The online step (learn + design + control + predict) of :class:`efuzzy.OnlineController`
    at exactly 1, 2, 4 and 8 active rules, every step redesigning all of them: p50, p99 and
    max of ``OnlineController.step_time``, against the learner-only step (``control=False``)
    on the same measurements (:func:`latency_case` says how the rule count is fixed).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import inspect
import itertools
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

import efuzzy
from efuzzy.controller import PDCController
from efuzzy.designers import local_models
from efuzzy.designers.lmi_designer import GAIN_CHECK_TOL
from efuzzy.lmi.certificate import check, closed_loop_check
from efuzzy.loop import ClosedLoop
from efuzzy.study import load as load_study
from efuzzy.study.runner import execute

from . import cases
from .baselines import NaivePort, Replay, clarabel_floor
from .harness import (
    RESULTS,
    header,
    interleaved,
    machine_state,
    markdown_table,
    ms,
    one_thread,
    speedups,
    timed,
    us,
)

#: The cvxpy DPP compilation is not attempted above this many LMI blocks: it grows steeply
#: with the block count (``docs/performance.md``).
DPP_MAX_BLOCKS = 500
SECTIONS = ("design", "loop", "levers", "learner", "growth", "breakdown", "latency")
BANDS = [0.0256, 0.0077]
REBUILD = "cvxpy rebuild"


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def same(a: Any, b: Any) -> bool:
    """Equal, counting two NaNs (no design attempted) as equal."""
    return a == b or (isinstance(a, float) and isinstance(b, float) and a != a and b != b)


def solves(solver: Any, problem: Any, calls: int):
    """``solver.solve`` on a fresh copy of ``problem`` at each of ``calls`` calls (the
    certificate is memoised per problem, so a repeated solve would skip it)."""
    pool = [dataclasses.replace(problem) for _ in range(calls)]
    return lambda: solver.solve(pool.pop())


# ------------------------------------------------------------------ design
def design_cases(quick: bool) -> list[tuple[str, int, int]]:
    """(designer, active rules, instances)."""
    scale = 4 if quick else 1
    rows = [("fuzzy-lyapunov", 1, 60), ("fuzzy-lyapunov", 2, 60), ("fuzzy-lyapunov", 4, 40),
            ("fuzzy-lyapunov", 8, 20), ("common-p", 8, 20), ("common-p", 30, 6),
            ("common-p", 60, 3)]
    return [(d, c, max(1, k // scale)) for d, c, k in rows]


def design_methods(dname: str, c: int, designer, instances, dpp_max_blocks: int):
    """``(methods, repeats)`` for :func:`~benchmarks.harness.interleaved`."""
    default = efuzzy.make("solver", "clarabel-direct")  # what design() uses, own instance
    solvers = {
        REBUILD: efuzzy.make("solver", "clarabel"),
        "cvxpy DPP": efuzzy.make("solver", "clarabel", dpp=True),
        "early_stop='off' (full solve)": efuzzy.make("solver", "clarabel-direct",
                                                     early_stop="off"),
        "lever: early_stop=1": efuzzy.make("solver", "clarabel-direct", early_stop=1),
        "full solve, tol 1e-8": efuzzy.make(
            "solver", "clarabel-direct", early_stop="off", feasibility_tol=None),
        "full solve, feasibility_tol=1e-4": efuzzy.make(
            "solver", "clarabel-direct", early_stop="off", feasibility_tol=1e-4),
    }
    if dname == "fuzzy-lyapunov":
        solvers["naive cvxpy port"] = NaivePort()
    rules = np.arange(c)
    problems = [designer.formulate(rb, x, rules) for rb, x in instances]
    if problems[0].structure.n_blocks > dpp_max_blocks:
        del solvers["cvxpy DPP"]
    fast = {1: 5, 2: 5, 4: 5, 8: 10}.get(c, 2) if dname == "fuzzy-lyapunov" else 2
    slow = (REBUILD, "cvxpy DPP", "naive cvxpy port")
    methods: dict[str, list] = {
        "default design()": [lambda rb=rb, x=x: designer.design(rb, x, rules)
                             for rb, x in instances],
        "direct backend alone": [solves(default, p, fast + 1) for p in problems],
        "raw clarabel setup+solve": [clarabel_floor(p, default) for p in problems],
    }
    for name, solver in solvers.items():
        methods[name] = [lambda rb=rb, x=x, s=solver: designer.design(rb, x, rules, s)
                         for rb, x in instances]
    order = ["default design()", "direct backend alone", "raw clarabel setup+solve", REBUILD,
             "cvxpy DPP", "early_stop='off' (full solve)", "lever: early_stop=1",
             "full solve, tol 1e-8", "full solve, feasibility_tol=1e-4",
             "naive cvxpy port"]
    methods = {name: methods[name] for name in order if name in methods}
    return methods, {name: 1 if name in slow else fast for name in methods}


def run_design(quick: bool) -> list[dict[str, Any]]:
    rows = []
    for dname, c, count in design_cases(quick):
        designer = efuzzy.make("designer", dname, zeta=1.5 if dname == "fuzzy-lyapunov" else None)
        instances = cases.models(c, count, 2021, "henon")
        methods, repeats = design_methods(dname, c, designer, instances,
                                          DPP_MAX_BLOCKS if not quick else DPP_MAX_BLOCKS // 4)
        timings = interleaved(methods, repeats)
        vs_rebuild = speedups(timings, REBUILD)
        floor = timings["raw clarabel setup+solve"].median
        backend = timings["direct backend alone"].median
        for name, t in timings.items():
            certs = [d.certified for d in t.results if hasattr(d, "certified")]
            rows.append({
                "designer": dname, "c": c, "method": name, "median": t.median, "p95": t.p95,
                "n": t.n, "vs_rebuild": vs_rebuild[name], "first": t.first,
                "vs_floor": t.median / floor, "vs_backend": t.median / backend,
                "certified": f"{sum(certs)}/{len(certs)}" if certs else "",
            })
        log(f"design {dname} c={c}: " + ", ".join(
            f"{name} {ms(t.median)} ms" for name, t in timings.items()))
    return rows


def design_markdown(rows: list[dict[str, Any]]) -> str:
    out = []
    for dname in dict.fromkeys(r["designer"] for r in rows):
        body = [
            [r["c"], r["method"], ms(r["median"]), ms(r["p95"]), r["n"],
             f"{r['vs_rebuild']:.1f}x", f"{r['vs_floor']:.2f}", f"{r['vs_backend']:.2f}",
             r["certified"], ms(r["first"])]
            for r in rows if r["designer"] == dname
        ]
        out.append(f"**{dname}** (times in ms)\n\n" + markdown_table(
            ["c", "method", "median", "p95", "calls", "faster than cvxpy rebuild",
             "/ raw clarabel", "/ direct backend", "certified", "first call"], body))
    return "\n".join(out)


# ------------------------------------------------------------------ loop
LOOP_REBUILD = "cvxpy rebuild (solver='clarabel')"
LOOP_VARIANTS: dict[str, dict[str, Any]] = {
    "default (clarabel-direct)": {},
    LOOP_REBUILD: {"solver": ("clarabel", {})},
    "cvxpy DPP (dpp=True)": {"solver": ("clarabel", {"dpp": True})},
    "naive cvxpy port": {"solver": ("naive", {})},
    "early_stop='off' (full solve)": {"solver": ("clarabel-direct", {"early_stop": "off"})},
    "full solve, tol 1e-8": {
        "solver": ("clarabel-direct", {"early_stop": "off", "feasibility_tol": None})},
    "lever: early_stop=1": {"solver": ("clarabel-direct", {"early_stop": 1})},
    "lever: reuse=True": {"designer": {"reuse": True}},
    "open loop (learner only)": {"open": True},
}
#: Control windows of the loop section: Fig. 5's (the paper's protocol, 100 designs) and one
#: controlled for most of the run (500 designs), where the design path dominates.
LOOP_WINDOWS: dict[str, tuple[int, int]] = {"fig5": (500, 600), "long": (100, 600)}
#: Variants run in the long window (the slow baselines only where they tell something).
LONG_VARIANTS = ("default (clarabel-direct)", LOOP_REBUILD, "naive cvxpy port",
                 "early_stop='off' (full solve)", "open loop (learner only)")


def loop_run(variant: dict[str, Any], control: tuple[int, int] = (500, 600), rho: float = 0.2,
             zeta: float = 1.5):
    """One full 600-step Henon closed loop (Table 2 / Fig. 5 configuration by default)."""
    learner = efuzzy.make("learner", "ss-fbem", rho=rho, rls_update="active")
    designer = solver = None
    if not variant.get("open"):
        designer = efuzzy.make("designer", "fuzzy-lyapunov", zeta=zeta,
                               **variant.get("designer", {}))
        name, params = variant.get("solver", ("clarabel-direct", {}))
        solver = NaivePort() if name == "naive" else efuzzy.make("solver", name, **params)
    return efuzzy.simulate("henon", learner, designer, solver, steps=600, control=control,
                           bands=BANDS)


def run_loop(quick: bool) -> dict[str, list[dict[str, Any]]]:
    """Both windows of :data:`LOOP_WINDOWS`: every variant in Fig. 5's, the
    :data:`LONG_VARIANTS` in the long one."""
    out = {}
    for window, control in LOOP_WINDOWS.items():
        names = list(LOOP_VARIANTS) if window == "fig5" else list(LONG_VARIANTS)
        reps = (2 if quick else 7) if window == "fig5" else (1 if quick else 3)
        timings = interleaved(
            {n: [lambda n=n, w=control: loop_run(LOOP_VARIANTS[n], w)] * reps for n in names})
        vs_rebuild = speedups(timings, LOOP_REBUILD)
        base = timings[LOOP_REBUILD].results[-1].metrics
        rows = []
        for name, t in timings.items():
            res = t.results[-1]
            m = res.metrics
            rows.append({
                "variant": name, "median": t.median, "p95": t.p95, "runs": t.n,
                "vs_rebuild": vs_rebuild[name], "solve": float(res.trajectory["solve_time"].sum()),
                "designs": m.get("designs", 0), "settling": m.get("settling_steps"),
                "certified": m.get("certified_fraction"), "energy": m.get("energy"),
                "same": "" if LOOP_VARIANTS[name].get("open") else (
                    "yes" if same(m["settling_steps"], base["settling_steps"])
                    and same(m["certified_fraction"], base["certified_fraction"]) else "no"),
            })
            log(f"loop {control} {name}: {ms(t.median)} ms")
        out[window] = rows
    return out


def loop_markdown(res: dict[str, list[dict[str, Any]]]) -> str:
    def number(v: Any, fmt: str) -> str:
        return "" if v is None or v != v else format(v, fmt)

    text = []
    for window, rows in res.items():
        k_on, k_off = LOOP_WINDOWS[window]
        body = [[r["variant"], ms(r["median"]), ms(r["p95"]), r["runs"],
                 f"{r['vs_rebuild']:.1f}x", ms(r["solve"]), r["designs"], r["settling"],
                 number(r["certified"], ".2f"), number(r["energy"], ".4f"), r["same"]]
                for r in rows]
        text.append(f"Control on {k_on} <= k < {k_off}:\n\n" + markdown_table(
            ["variant", "median ms", "p95 ms", "runs", "faster than cvxpy rebuild",
             "solver ms (one run)", "designs", "settling", "certified", "energy",
             "same settling & certified as rebuild"], body))
    return "\n".join(text)


# ------------------------------------------------------------------ levers
LEVER_VARIANTS: dict[str, dict[str, dict[str, Any]]] = {
    "default": {},
    "early_stop='off' (full solve)": {"solver": {"early_stop": "off"}},
    "full solve, tol 1e-8": {
        "solver": {"early_stop": "off", "feasibility_tol": None}},
    "full solve, feasibility_tol=1e-4": {"solver": {"early_stop": "off", "feasibility_tol": 1e-4}},
    "early_stop=1": {"solver": {"early_stop": 1}},
    "reuse=True": {"designer": {"reuse": True}},
    "reuse=True + early_stop='off'": {"designer": {"reuse": True},
                                      "solver": {"early_stop": "off"}},
}


def lever_config(run: Any, mod: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """``run``'s configuration with the lever's parameters, where its designer or solver
    has them (``reuse`` for LMI designers, the solver levers for ``clarabel-direct``), and
    the trajectory kept (its ``solve_time`` column is the solver time)."""
    cfg = copy.deepcopy(run.config)
    cfg["params"]["history"] = True
    for group, params in mod.items():
        plugin = cfg["plugins"].get(group)
        if plugin is not None and set(params) <= set(
                inspect.signature(efuzzy.get(group, plugin["name"])).parameters):
            plugin["params"].update(params)
    return cfg


def lever_pass(runs: list[Any], mod: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Every run with the lever: metrics and total solver seconds."""
    metrics, solve = [], 0.0
    for run in runs:
        row, artifacts = execute(run.key, lever_config(run, mod), run.seed)
        if row["status"] != "ok":
            raise RuntimeError(f"run {run.key} failed: {row['error']}")
        metrics.append(row)
        solve += float(artifacts["trajectory"]["solve_time"].sum())
    return {"metrics": metrics, "solve": solve}


def run_levers(quick: bool, studies: tuple[str, ...] = ("table2", "robustness")) -> dict:
    """Every lever variant on every run of ``studies``."""
    root = Path(__file__).resolve().parent.parent
    runs = [r for s in studies for r in load_study(root / "studies" / f"{s}.toml").runs()]
    if quick:
        runs = runs[::4]
    timings = interleaved({name: [lambda mod=mod: lever_pass(runs, mod)]
                           for name, mod in LEVER_VARIANTS.items()}, warmup=False)
    variants = {name: {**t.results[0], "wall": t.times[0]} for name, t in timings.items()}
    for name, v in variants.items():
        log(f"levers {name}: {v['wall']:.1f} s")
    return {"runs": len(runs), "studies": studies, "variants": variants}


def levers_markdown(res: dict[str, Any]) -> str:
    base = res["variants"]["default"]["metrics"]
    body = []
    for name, v in res["variants"].items():
        pairs = list(zip(base, v["metrics"], strict=True))
        same_s = sum(same(a.get("settling_steps"), b.get("settling_steps")) for a, b in pairs)
        same_c = sum(same(a.get("certified_fraction"), b.get("certified_fraction"))
                     for a, b in pairs)
        diffs = [f"{b['settling_steps']} vs {a['settling_steps']}"
                 for a, b in pairs if not same(a.get("settling_steps"), b.get("settling_steps"))]
        body.append([name, f"{same_s}/{len(base)}", f"{same_c}/{len(base)}",
                     f"{v['solve']:.2f}", f"{v['wall']:.1f}", "; ".join(diffs[:6])])
    return (f"{res['runs']} runs ({' + '.join(res['studies'])}); differences are settling "
            "steps 'variant vs default'.\n\n" + markdown_table(
                ["variant", "same settling", "same certified fraction", "solver s (all runs)",
                 "wall s", "settling that changed"], body))


# ------------------------------------------------------------------ learner
def per_sample(learner, xs: np.ndarray, xn: np.ndarray, u: np.ndarray) -> list[float]:
    """Wall time of each ``learn_one`` call."""
    out = []
    clock = time.perf_counter
    for k in range(xs.shape[0]):
        t0 = clock()
        learner.learn_one(xs[k], u, xn[k])
        out.append(clock() - t0)
    return out


def fixed_rules(c: int, n: int, samples: int, seed: int = 0):
    """A learner holding exactly ``c`` rules in ``n`` dimensions and a stream that creates none.

    Rules are point granules spaced 3 rho apart along ``x1``; every timed sample lies within
    rho/4 of a rule's centre in each dimension, so it falls in that rule's expansion region
    and the rule stays narrower than rho. Targets follow a smooth map
    ``x(k+1) = 0.5 tanh(W x(k))``.
    """
    rng = np.random.default_rng([seed, c, n])
    rho = 0.1
    learner = efuzzy.make("learner", "ss-fbem", rho=rho)
    W = rng.standard_normal((n, n)) / np.sqrt(n)
    centres = np.zeros((c, n))
    centres[:, 0] = 3 * rho * np.arange(c)
    u = np.zeros(1)
    for p in centres:
        learner.learn_one(p, u, 0.5 * np.tanh(W @ p))
    assert learner.n_rules == c
    xs = centres[rng.integers(0, c, samples)] + rng.uniform(-rho / 4, rho / 4, (samples, n))
    return learner, xs, 0.5 * np.tanh(xs @ W.T), u


def run_learner(quick: bool) -> dict[str, Any]:
    """Per-sample ``learn_one`` times of every configuration, one repetition after another
    (each visiting every configuration, in a rotated order)."""
    samples = 1000 if quick else 3000
    reps = 3 if quick else 7
    counts, dims = (10, 30, 60, 100, 300, 1000), (2, 5, 10, 20)
    # the Henon stream at rho = 0.1 (the paper's 60-rule row of Table 1)
    stream = cases.henon_orbit(600 + reps * samples)
    u = np.zeros(1)
    henon = efuzzy.make("learner", "ss-fbem", rho=0.1)
    for k in range(600):
        henon.learn_one(stream[k], u, stream[k + 1])
    start = henon.n_rules

    def henon_rep(r: int):
        lo = 600 + r * samples
        return lambda: per_sample(henon, stream[lo:lo + samples],
                                  stream[lo + 1:lo + samples + 1], u)

    methods: dict[Any, list] = {"henon": [henon_rep(r) for r in range(reps)]}
    methods.update({("rules", c): [lambda c=c, r=r: per_sample(*fixed_rules(c, 2, samples, r))
                                   for r in range(reps)] for c in counts})
    methods.update({("dims", n): [lambda n=n, r=r: per_sample(*fixed_rules(60, n, samples, r))
                                  for r in range(reps)] for n in dims})
    timings = interleaved(methods, warmup=False)

    def samples_of(key):
        return [t for rep in timings[key].results for t in rep]

    log("learner done")
    return {"henon": {"times": samples_of("henon"), "rules": (start, henon.n_rules)},
            "rules": {c: samples_of(("rules", c)) for c in counts},
            "dims": {n: samples_of(("dims", n)) for n in dims}}


def median_p95(values: list[float]) -> tuple[float, float]:
    a = np.asarray(values, dtype=float)
    return float(np.median(a)), float(np.percentile(a, 95))


def linear_fit(cs: list[int], t: list[float]) -> tuple[float, float, float]:
    """Least-squares ``t = a + b c``: (a, b, R^2)."""
    cs_, t_ = np.asarray(cs, float), np.asarray(t, float)
    b, a = np.polyfit(cs_, t_, 1)
    resid = t_ - (a + b * cs_)
    return float(a), float(b), float(1 - resid.var() / t_.var())


def learner_markdown(res: dict[str, Any]) -> str:
    med, p95 = median_p95(res["henon"]["times"])
    lo, hi = res["henon"]["rules"]
    text = (f"Henon stream, rho = 0.1, {lo} -> {hi} rules during the timing: "
            f"**{1 / med:,.0f} samples/s** (median {us(med)} us per sample, p95 {us(p95)} us).\n\n")
    cs = sorted(res["rules"])
    meds = [median_p95(res["rules"][c])[0] for c in cs]
    a, b, r2 = linear_fit(cs, meds)
    body = [[c, us(m), us(median_p95(res["rules"][c])[1]), f"{1 / m:,.0f}",
             us(a + b * c)] for c, m in zip(cs, meds, strict=True)]
    text += ("Fixed rule counts in 2-D (one active rule per sample):\n\n" + markdown_table(
        ["rules", "median us/sample", "p95 us/sample", "samples/s", "fit a + b c"], body)
        + f"\nLinear fit: a = {1e6 * a:.1f} us, b = {1e9 * b:.1f} ns per rule, "
          f"R^2 = {r2:.4f}.\n\n")
    body = [[n, us(median_p95(ts)[0]), us(median_p95(ts)[1]), f"{1 / median_p95(ts)[0]:,.0f}"]
            for n, ts in sorted(res["dims"].items())]
    text += "State dimension at 60 rules:\n\n" + markdown_table(
        ["n", "median us/sample", "p95 us/sample", "samples/s"], body)
    return text


# ------------------------------------------------------------------ growth
def run_growth(quick: bool) -> dict[str, Any]:
    count = 4 if quick else 12
    designer = efuzzy.make("designer", "fuzzy-lyapunov")
    solver = efuzzy.make("solver", "clarabel-direct")

    def measure(instances, c):
        rules = np.arange(c)
        timings = interleaved({
            "design": [lambda rb=rb, x=x: designer.design(rb, x, rules, solver)
                       for rb, x in instances],
            "floor": [clarabel_floor(designer.formulate(rb, x, rules), solver)
                      for rb, x in instances],
        }, repeats=3)
        d, f = timings["design"], timings["floor"]
        return {"design": (d.median, d.p95), "floor": (f.median, f.p95),
                "certified": sum(r.certified for r in d.results), "count": len(instances)}

    out = {"rules": {c: measure(cases.models(c, count, 2021, "henon"), c)
                     for c in (1, 2, 3, 4, 6, 8)},
           "dims": {n: measure(cases.unstable_models(n, 2, count), 2)
                    for n in (2, 3, 4, 6, 8, 10)}}
    log("growth done")
    return out


def growth_markdown(res: dict[str, Any]) -> str:
    def rows(part):
        return [[k, ms(v["design"][0]), ms(v["floor"][0]), ms(v["design"][0] - v["floor"][0]),
                 f"{v['design'][0] / v['floor'][0]:.2f}", f"{v['certified']}/{v['count']}"]
                for k, v in sorted(part.items())]

    head = ["default design() ms", "raw clarabel ms", "difference ms", "ratio", "certified"]
    return ("Active rules (fuzzy-lyapunov, zeta = 1.5, Henon family, n = 2):\n\n"
            + markdown_table(["c"] + head, rows(res["rules"]))
            + "\nState dimension (fuzzy-lyapunov, 2 active rules, random unstable models, "
              "B = e1):\n\n" + markdown_table(["n"] + head, rows(res["dims"])))


def growth_plot(path: Path, design_rows, growth, learner) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(11, 8))
    if growth:
        cs = sorted(growth["rules"])
        for key, label in (("design", "fuzzy-lyapunov default design()"),
                           ("floor", "fuzzy-lyapunov raw clarabel")):
            ax[0, 0].plot(cs, [1e3 * growth["rules"][c][key][0] for c in cs], "o-", label=label)
        ns = sorted(growth["dims"])
        for key, label in (("design", "default design()"), ("floor", "raw clarabel")):
            ax[0, 1].plot(ns, [1e3 * growth["dims"][n][key][0] for n in ns], "o-", label=label)
    if design_rows:
        for method, style in ((REBUILD, "s--"), ("default design()", "o:")):
            pts = sorted((r["c"], r["median"]) for r in design_rows
                         if r["method"] == method and r["designer"] == "common-p")
            if pts:
                ax[0, 0].plot([p[0] for p in pts], [1e3 * p[1] for p in pts], style,
                              label=f"common-p {method}")
        pts = sorted((r["c"], r["median"]) for r in design_rows
                     if r["method"] == REBUILD and r["designer"] == "fuzzy-lyapunov")
        ax[0, 0].plot([p[0] for p in pts], [1e3 * p[1] for p in pts], "s-",
                      label="fuzzy-lyapunov cvxpy rebuild")
    ax[0, 0].set(xscale="log", yscale="log", xlabel="rules in the design",
                 ylabel="ms per design", title="Design cost vs rules")
    ax[0, 1].set(yscale="log", xlabel="state dimension n (2 active rules)",
                 ylabel="ms per design", title="Design cost vs state dimension")
    if learner:
        cs = sorted(learner["rules"])
        meds = [1e6 * median_p95(learner["rules"][c])[0] for c in cs]
        a, b, _ = linear_fit(cs, [m / 1e6 for m in meds])
        ax[1, 0].plot(cs, meds, "o", label="measured (median)")
        ax[1, 0].plot(cs, [1e6 * (a + b * c) for c in cs], "-",
                      label=f"{1e6 * a:.1f} us + {1e9 * b:.1f} ns x rules")
        ns = sorted(learner["dims"])
        ax[1, 1].plot(ns, [1e6 * median_p95(learner["dims"][n])[0] for n in ns], "o-")
    ax[1, 0].set(xlabel="rules (2-D)", ylabel="us per sample",
                 title="learn_one cost vs rules (linear)")
    ax[1, 1].set(xlabel="state dimension n (60 rules)", ylabel="us per sample",
                 title="learn_one cost vs state dimension")
    for a_ in ax.flat:
        a_.grid(True, which="both", alpha=0.3)
        if a_.get_legend_handles_labels()[0]:
            a_.legend(fontsize=8)
    fig.suptitle("efuzzy: cost growth (one BLAS thread)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------ breakdown
CERTIFICATE = "certificate (eigenvalues of every block; inside solve() when it stops early)"


def design_stages(designer, solver, native, rb, x, rules, replay) -> dict[str, float]:
    """One pass over the stages of ``LMIDesigner.design``, run one after the other as the
    pipeline runs them, through the public pipeline (``local_models``, ``formulate``,
    ``solve``, ``check``, ``gains``, ``closed_loop_check``); 'rest' is a whole ``design()``
    call minus the stages. ``native`` is a Clarabel solver set up from the same structure
    (:meth:`~efuzzy.solvers.ClarabelDirect.native_problem`), for the solve's two parts."""
    clock = time.perf_counter
    t0 = clock()
    local_models(rb, x, rules, designer.affine)
    t1 = clock()
    problem = designer.formulate(rb, x, rules)
    t2 = clock()
    b = problem.g0 - problem.target * problem.structure.identity_svec
    rule = solver.stop_rule(problem)
    t3 = clock()
    native.update(A=-problem.G_data, b=b)
    t4 = clock()
    if rule is not None:
        native.set_termination_callback(rule)
    native.solve()
    t5 = clock()
    native.unset_termination_callback()
    sol = solver.solve(problem)
    t6 = clock()
    fresh = designer.formulate(rb, x, rules)  # the certificate is memoised per problem
    t6b = clock()
    check(fresh, sol.y)
    t7 = clock()
    _, claims, _ = designer.gains(problem, sol.y, problem.meta["models"])
    t8 = clock()
    closed_loop_check(claims["G"], claims["P_now"], claims["P_next"], GAIN_CHECK_TOL)
    t9 = clock()
    designer.design(rb, x, rules, solver)
    t10 = clock()
    designer.design(rb, x, rules, replay)
    t11 = clock()
    parts = {
        "validate rules, state, models; offsets": t1 - t0,
        "build the LMI problem (template)": t2 - t1 - (t1 - t0),
        "direct backend solve()": t6 - t5,
        CERTIFICATE: t7 - t6b,
        "gains K = Q X^-1": t8 - t7,
        "gain check (decreases, radius bound)": t9 - t8,
    }
    out = dict(parts)
    inside = parts[CERTIFICATE] if sol.message.startswith("early stop") else 0.0
    out["rest of design() (Design, dicts)"] = (t10 - t9) - sum(parts.values()) + inside
    out["whole design()"] = t10 - t9
    out["of the solve: Clarabel data update"] = t4 - t3
    out["of the solve: Clarabel iterations (early stop as the default)"] = t5 - t4
    out["design() with the solve replayed (its Python alone)"] = t11 - t10
    return out


def design_breakdown(counts: tuple[int, ...], reps: int) -> dict[int, list[tuple[str, float]]]:
    """Median time of each stage of one fuzzy-lyapunov design per rule count; the counts
    alternate pass by pass so that load on the machine hits them alike."""
    import clarabel

    stages = {}
    for c in counts:
        designer = efuzzy.make("designer", "fuzzy-lyapunov")
        solver = efuzzy.make("solver", "clarabel-direct")
        rb, x = cases.models(c, 5, 2021, "henon")[1]
        rules = np.arange(c)
        designer.design(rb, x, rules, solver)
        problem = designer.formulate(rb, x, rules)
        native = clarabel.DefaultSolver(*solver.native_problem(problem))
        replay = Replay(solver.solve(problem))
        stages[c] = [lambda a=(designer, solver, native, rb, x, rules, replay): design_stages(*a)
                     ] * reps
    timings = interleaved(stages, warmup=False)
    return {c: [(k, float(np.median([r[k] for r in t.results]))) for k in t.results[0]]
            for c, t in timings.items()}


def loop_breakdown(reps: int) -> dict[str, dict[str, float]]:
    """Mean cost per step of each part of ``ClosedLoop.step``, outside and inside the window,
    from wrappers around the parts during full 600-step runs (Fig. 5 configuration)."""
    acc: dict[str, dict[str, float]] = {"outside": defaultdict(float),
                                        "inside": defaultdict(float)}
    steps = {"outside": 0, "inside": 0}
    where = ["outside"]

    def wrap(obj, attr, label):
        f = getattr(obj, attr)

        def g(*a, **k):  # a bare clock: a call through the harness would add to the part
            t0 = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                acc[where[0]][label] += time.perf_counter() - t0

        setattr(obj, attr, g)

    for _ in range(reps):
        learner = efuzzy.make("learner", "ss-fbem", rho=0.2, rls_update="active")
        plant = efuzzy.make("plant", "henon")
        designer = efuzzy.make("designer", "fuzzy-lyapunov", zeta=1.5)
        ctrl = PDCController(designer)
        loop = ClosedLoop(plant, learner, ctrl, (500, 600))
        for obj, attr, label in (
            (learner, "learn_one", "learner.learn_one"), (learner, "rule_base", "rule_base()"),
            (learner, "predict_one", "learner.predict_one"), (plant, "step", "plant.step"),
            (ctrl, "update", "controller.update (incl. design)"),
            (designer, "design", "  of which design()"),
            (ctrl, "control", "controller.control (PDC law)"),
        ):
            wrap(obj, attr, label)
        for k in range(600):
            where[0] = "inside" if 500 <= k < 600 else "outside"
            acc[where[0]]["whole step"] += timed(loop.step)[0]
            steps[where[0]] += 1
    out = {}
    for part, d in acc.items():
        per = {k: v / steps[part] for k, v in d.items()}
        children = sum(v for k, v in per.items() if k not in ("whole step", "  of which design()"))
        per["rest of step (measure, checks, rb.active, record)"] = per["whole step"] - children
        out[part] = per
    return out


def run_breakdown(quick: bool) -> dict[str, Any]:
    out = {"design": design_breakdown((1, 4), 200 if quick else 2000),
           "loop": loop_breakdown(2 if quick else 5),
           "simulate": interleaved({"simulate": [lambda: loop_run({})] * 3},
                                   warmup=False)["simulate"].median}
    log("breakdown done")
    return out


def breakdown_markdown(res: dict[str, Any]) -> str:
    stages = [k for k, _ in res["design"][1]]
    body = [[k] + [us(dict(res["design"][c])[k]) for c in (1, 4)] for k in stages]
    text = "One design, median us per stage (fuzzy-lyapunov, one instance):\n\n" + markdown_table(
        ["stage", "c = 1", "c = 4"], body)
    parts = list(dict.fromkeys(list(res["loop"]["outside"]) + list(res["loop"]["inside"])))
    body = [[k, us(res["loop"]["outside"].get(k, 0.0)), us(res["loop"]["inside"].get(k, 0.0))]
            for k in parts]
    text += ("\nOne loop step, mean us per step (Fig. 5 configuration, 500 steps outside and "
             "100 inside the control window):\n\n" + markdown_table(
                 ["part", "outside the window", "inside the window"], body))
    per_step = 500 * res["loop"]["outside"]["whole step"] + 100 * res["loop"]["inside"][
        "whole step"]
    text += (f"\n`simulate()` of the same loop: {ms(res['simulate'])} ms in all, of which the "
             f"600 steps {ms(per_step)} ms; the rest builds the trajectory DataFrame and the "
             "metrics.\n")
    return text


# ------------------------------------------------------------------ latency
#: Active rule counts of the latency section.
LATENCY_RULES = (1, 2, 4, 8)
#: The latency section's plant, ``x(k+1) = A x(k) + B u(k) + w(k)``: three states, one input,
#: one unstable mode (eigenvalues 1.1, 0.9, 0.8), ``w`` Gaussian with std LATENCY_NOISE.
LATENCY_A = np.array([[1.1, 0.2, 0.0], [0.0, 0.9, 0.2], [0.0, 0.0, 0.8]])
LATENCY_B = np.array([[0.0], [0.0], [1.0]])
LATENCY_NOISE = 0.001
LATENCY_RHO = 0.2
#: Consecutive steps of one controller in the latency section's interleaving.
LATENCY_BLOCK = 10


def latency_learner(c: int, seed: int = 0):
    """An ``ss-fbem`` learner (rho = 0.2, raw coordinates, known B, RLS on every active rule)
    holding exactly ``c`` rules, one at each of ``c`` corners of the cube ``[-0.6 rho,
    0.6 rho]^3`` (the corners differing in the first ``log2 c`` axes), each learnt from 30
    transitions of the plant within ``0.08 rho`` of its corner (per axis). Two corners differ
    by ``1.2 rho`` on some axis, so a sample near one lies in no other rule's expansion region,
    eq. (exp): each corner makes its own rule."""
    rng = np.random.default_rng([seed, c])
    learner = efuzzy.make("learner", "ss-fbem", rho=LATENCY_RHO, input_matrix=LATENCY_B,
                          rls_update="active")
    j = int(round(np.log2(c)))
    for signs in itertools.product((-1.0, 1.0), repeat=j):
        corner = np.full(3, -0.6 * LATENCY_RHO)
        corner[:j] *= -np.asarray(signs)
        for _ in range(30):
            x = corner + rng.uniform(-0.08, 0.08, 3) * LATENCY_RHO
            u = rng.standard_normal(1)
            learner.learn_one(x, u, LATENCY_A @ x + LATENCY_B @ u)
    if learner.n_rules != c:
        raise RuntimeError(f"latency learner: {learner.n_rules} rules, expected {c}")
    return learner


def latency_case(c: int, steps: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The measurements ``y(0..steps-1)`` and inputs of the closed loop with ``c`` active
    rules.

    The loop (the plant above, from ``x(0) = 0``, :class:`efuzzy.OnlineController` with
    :func:`latency_learner` and ``fuzzy-lyapunov``, the defaults otherwise) is run once,
    untimed, and its measurements recorded; the timed controllers replay them (the online one
    then commands the same inputs, checked). Every
    measurement stays in ``[-0.25 rho, 0.25 rho]^3``, which lies in the expansion region of
    every corner's rule however their supports stretch toward it (each stays narrower than
    rho): all ``c`` rules are active at every step and no rule is created. RLS updates every
    active rule at every step, so every controlled step redesigns all ``c`` rules. The counts
    are checked from the log (``rules`` and ``active`` columns).
    """
    rng = np.random.default_rng([seed, c, 1])
    ctl = efuzzy.OnlineController(latency_learner(c, seed), "fuzzy-lyapunov")
    x, ys, us_ = np.zeros(3), [], []
    for _ in range(steps):
        ys.append(x)
        us_.append(ctl.step(x))
        x = LATENCY_A @ x + LATENCY_B @ us_[-1] + LATENCY_NOISE * rng.standard_normal(3)
    ys = np.array(ys)
    if np.abs(ys).max() > 0.25 * LATENCY_RHO:
        raise RuntimeError(f"latency case c={c}: the state left the box ({np.abs(ys).max()})")
    check_rule_counts(ctl.log, c)
    return ys, np.array(us_)


def check_rule_counts(log, c: int) -> None:
    """Every step of ``log`` had ``c`` rules, all active."""
    if not ((log["rules"] == c).all() and (log["active"] == c).all()):
        raise RuntimeError(f"latency case c={c}: rules {sorted(set(log['rules']))}, active "
                           f"{sorted(set(log['active']))}")


def latency_block(ctl: Any, ys: np.ndarray, control: bool) -> list[float]:
    """``step_time`` of each of the steps ``ys`` of ``ctl``."""
    times = []
    for y in ys:
        ctl.step(y, control)
        times.append(ctl.step_time)
    return times


def run_latency(quick: bool) -> dict[str, Any]:
    """``step_time`` of every step of the online and the learner-only controller at each rule
    count, after untimed warm-up steps; the controllers take turns in blocks of
    :data:`LATENCY_BLOCK` steps (a controller in a real loop steps alone: a turn per step
    would start every step with another controller's data in the caches)."""
    warm, steps = (20, 150) if quick else (50, 2000)
    methods: dict[Any, list] = {}
    controllers, inputs = {}, {}
    for c in LATENCY_RULES:
        ys, inputs[c] = latency_case(c, warm + steps)
        for mode in ("online", "learner only"):
            ctl = efuzzy.OnlineController(latency_learner(c), "fuzzy-lyapunov")
            control = mode == "online"
            for y in ys[:warm]:
                ctl.step(y, control)
            methods[(mode, c)] = [
                lambda ctl=ctl, block=ys[lo:lo + LATENCY_BLOCK], on=control: latency_block(
                    ctl, block, on) for lo in range(warm, warm + steps, LATENCY_BLOCK)]
            controllers[(mode, c)] = ctl
    timings = interleaved(methods, warmup=False)
    out: dict[str, Any] = {"steps": steps, "warm": warm, "rows": []}
    for c in LATENCY_RULES:
        online, learn = controllers[("online", c)], controllers[("learner only", c)]
        check_rule_counts(online.log, c)
        check_rule_counts(learn.log, c)
        if not np.array_equal(online.log[["u1"]].to_numpy(), inputs[c]):
            raise RuntimeError(f"latency case c={c}: the replay commanded other inputs")
        timed_log = online.log.iloc[warm:]
        status = timed_log["design"].value_counts().to_dict()
        t_on = np.concatenate(timings[("online", c)].results)
        t_lo = np.concatenate(timings[("learner only", c)].results)
        out["rows"].append({
            "c": c, "online": t_on, "learner": t_lo, "status": status,
            "solve": timed_log["solve_time"].to_numpy(),
        })
        log(f"latency c={c}: online p50 {ms(np.median(t_on))} ms, learner only "
            f"{us(np.median(t_lo))} us")
    return out


def latency_markdown(res: dict[str, Any]) -> str:
    def q(t, p):
        return float(np.percentile(t, p))

    body = []
    for r in res["rows"]:
        on, lo = r["online"], r["learner"]
        st = r["status"]
        certified = st.get("certified", 0) + st.get("relaxed", 0)
        designs = certified + st.get("failed", 0)
        body.append([
            r["c"], ms(q(on, 50)), ms(q(on, 99)), ms(on.max()), ms(q(r["solve"], 50)),
            us(q(lo, 50)), us(q(lo, 99)),
            us(lo.max()), f"{q(on, 50) / q(lo, 50):.0f}x", f"{q(on, 99) / q(lo, 99):.0f}x",
            f"{designs} ({certified})",
        ])
    return (f"{res['steps']} timed steps per rule count after {res['warm']} untimed ones, in "
            f"turns of {LATENCY_BLOCK} steps, "
            "every step redesigning all active rules (fuzzy-lyapunov, zeta = 1.5, "
            "clarabel-direct, 3 states, 1 input).\n\n" + markdown_table(
                ["active rules", "online p50 ms", "p99 ms", "max ms", "solver p50 ms",
                 "learner only p50 us",
                 "p99 us", "max us", "p50 ratio", "p99 ratio", "designs (certified)"], body))


# ------------------------------------------------------------------ main
WRITERS = {"design": ("Design path", design_markdown), "loop": ("Closed loop", loop_markdown),
           "levers": ("Levers on Table 2 and the switch-on sweep", levers_markdown),
           "learner": ("Learner", learner_markdown), "growth": ("Growth", growth_markdown),
           "breakdown": ("Where the time goes", breakdown_markdown),
           "latency": ("Online step latency", latency_markdown)}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sections", nargs="*", help=f"any of {', '.join(SECTIONS)} (default: all)")
    parser.add_argument("--quick", action="store_true", help="fewer instances and repetitions")
    parser.add_argument("--out", type=Path, default=None, help="markdown file to write")
    parser.add_argument("--studies", default="table2,robustness",
                        help="studies of the levers section (comma-separated names in studies/)")
    args = parser.parse_args(argv)
    unknown = sorted(set(args.sections) - set(SECTIONS))
    if unknown:
        parser.error(f"unknown section(s) {unknown}; choose from {list(SECTIONS)}")
    sections = args.sections or list(SECTIONS)
    name = "perf" if not args.sections else "perf_" + "_".join(sections)
    out_md = args.out or RESULTS / (name + ("_quick" if args.quick else "") + ".md")
    before = machine_state()
    studies = tuple(args.studies.split(","))
    runners = {"design": run_design, "loop": run_loop,
               "levers": lambda quick: run_levers(quick, studies),
               "learner": run_learner, "growth": run_growth, "breakdown": run_breakdown,
               "latency": run_latency}
    t0 = time.perf_counter()
    with one_thread():
        res = {s: runners[s](args.quick) for s in sections}
    command = " ".join(["python -m benchmarks.perf", *(["--quick"] if args.quick else []),
                        *args.sections])
    parts = [header("efuzzy performance record", command, time.perf_counter() - t0, before)]
    for s in sections:
        title, fn = WRITERS[s]
        parts.append(f"## {title}\n\n" + fn(res[s]))
    text = "\n".join(parts)
    out_md.parent.mkdir(parents=True, exist_ok=True)
    out_md.write_text(text)
    if {"growth", "learner"} & set(sections):
        growth_plot(out_md.with_name(out_md.stem + "_growth.png"), res.get("design"),
                    res.get("growth"), res.get("learner"))
    print(text)


if __name__ == "__main__":
    main()
