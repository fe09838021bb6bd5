"""The reliability table of ``docs/reliability.md``, recomputed from the tests' own material.

1. **Bad input** -- every case of the validation catalogue
   (``tests/test_reliability_validation.py::CASES``) and every hypothesis example of the fuzz
   tests (``tests/test_fuzz.py``), counted by kind: rejected with a documented error and a
   message, or accepted; anything else fails the script.
2. **Solver faults** -- audited closed-loop runs of the Henon map with the paper's designer
   on a chain of :class:`~efuzzy.testing.faults.FaultySolver` members
   (:func:`~efuzzy.testing.faults.fault_campaign_run`), over ``--seeds`` seeds and five fault
   rates, with and without sensor faults: faults injected by kind, designs, certified designs
   re-verified by the audit, uncertified gains applied.
3. **Long run** -- ``benchmarks/long_run.py`` (10^6 learner-only steps), or its ``--json``
   output given with ``--long-run``.
4. **Kill and resume** -- the study engineer's SIGKILL test
   (``tests/test_study_runner.py``), run as is, with the resumed run's report and the store
   read back: rows, distinct keys, expected keys.

    python benchmarks/reliability_table.py                          # ~3 min (the 1e6 run)
    python benchmarks/reliability_table.py --long-run results.json  # reuse a long run

Writes ``benchmarks/results/reliability.md`` and ``.json`` (``--out``) and prints the table.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import re
import subprocess
import sys
import tempfile
import time
import warnings
from collections import Counter
from pathlib import Path
from typing import Any

import pandas as pd
from threadpoolctl import threadpool_limits

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))  # the tests' helper modules (_designers)
sys.path.insert(1, str(ROOT / "benchmarks"))

RATES = (0.1, 0.3, 0.5, 0.7, 0.9)


def _module(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[path.stem] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def bad_inputs() -> dict[str, Any]:
    validation = _module(ROOT / "tests" / "test_reliability_validation.py")
    by_kind: Counter[str] = Counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # overflow in a rejected huge sample
        for case in validation.CASES:
            validation.check_case(case)  # raises unless rejected with the expected message
            by_kind[case.kind] += 1
    fuzz = _module(ROOT / "tests" / "test_fuzz.py")
    for name in sorted(n for n in dir(fuzz) if n.startswith("test_fuzz_")):
        getattr(fuzz, name)()  # raises if anything undocumented escaped
    fuzzed = {f"{target} ({outcome})": n for (target, outcome), n in sorted(fuzz.COUNTS.items())}
    return {"catalogue": dict(by_kind), "catalogue_total": sum(by_kind.values()),
            "fuzz": fuzzed, "fuzz_total": sum(fuzz.COUNTS.values()),
            "fuzz_rejected": sum(n for (_, o), n in fuzz.COUNTS.items() if o == "rejected"),
            "escaped": 0}


def solver_faults(seeds: int) -> dict[str, Any]:
    from efuzzy.testing.faults import fault_campaign_run

    runs = []
    with threadpool_limits(1):
        for seed in range(seeds):
            for rate in RATES:
                runs.append({"sensor": 0.0, **fault_campaign_run(seed, rate)})
            runs.append({"sensor": 0.05, **fault_campaign_run(seed, 0.5, sensor_rate=0.05)})
    df = pd.DataFrame(runs)
    kinds = [c for c in df.columns if c.startswith("injected_")]
    return {
        "runs": len(df), "injected": int(df["injected"].sum()),
        "by_kind": {c.removeprefix("injected_"): int(df[c].sum()) for c in kinds},
        "sensor_faults": int(df["sensor_faults"].sum()), "designs": int(df["designs"].sum()),
        "certified": int(df["certified"].sum()), "verified": int(df["verified"].sum()),
        "rejected_by_audit": int(df["rejected"].sum()),
        "control_steps": int(df["control_steps"].sum()),
        "uncertified_applied": int(df["uncertified_applied"].sum()),
        "failed_steps": int(df["failed_steps"].sum()),
        "settled": int(df["settling_steps"].notna().sum()),
    }


def kill_and_resume() -> dict[str, Any]:
    runner_tests = _module(ROOT / "tests" / "test_study_runner.py")
    seen: list[subprocess.CompletedProcess] = []
    real_run = subprocess.run

    def run(*args, **kwargs):  # keep the resumed run's report
        out = real_run(*args, **kwargs)
        seen.append(out)
        return out

    runner_tests.subprocess.run = run
    try:
        with tempfile.TemporaryDirectory() as tmp:
            runner_tests.test_sigkill_in_the_middle_then_resume_loses_and_duplicates_nothing(
                Path(tmp))
            df = pd.read_parquet(Path(tmp) / "out" / "results.parquet")
            study = runner_tests.Study.from_toml(Path(tmp) / "kill.toml")
            expected = {r.key for r in study.runs()}
    finally:
        runner_tests.subprocess.run = real_run
    stored = re.search(r"(\d+) runs, (\d+) already in the store", seen[-1].stderr)
    return {"runs": len(expected), "stored_before_resume": int(stored.group(2)),
            "rows": len(df), "distinct_keys": int(df["key"].nunique()),
            "lost": len(expected - set(df["key"])),
            "duplicated": int(len(df) - df["key"].nunique())}


def table(res: dict[str, Any]) -> str:
    b, f, lr, k = res["bad_inputs"], res["solver_faults"], res["long_run"], res["kill_resume"]
    run, spd = lr["long_run"], lr["spd"]
    kinds = ", ".join(f"{kind} {n}" for kind, n in b["catalogue"].items())
    fuzz = ", ".join(f"{t} {n}" for t, n in b["fuzz"].items())
    by_kind = ", ".join(f"{kind} {n}" for kind, n in f["by_kind"].items())
    traced = ", ".join(f"{int(s):,} steps: {kb:.1f} kB" for s, kb in lr["traced_peak_kb"].items())
    rows = [
        ("Bad inputs (catalogue)", f"{b['catalogue_total']} cases: {kinds}",
         f"all {b['catalogue_total']} rejected with a documented error naming the argument "
         "and the value"),
        ("Bad inputs (fuzzing)", f"{b['fuzz_total']:,} hypothesis cases: {fuzz}",
         f"{b['fuzz_rejected']:,} rejected, the rest valid and run; {b['escaped']} "
         "undocumented exceptions"),
        ("Solver faults", f"{f['injected']:,} faults in {f['runs']} closed-loop runs "
         f"({by_kind}), plus {f['sensor_faults']:,} dropped sensor samples",
         f"{f['designs']:,} designs, {f['certified']:,} certified, {f['verified']:,} "
         f"re-verified by the audit ({f['rejected_by_audit']} rejected); "
         f"**{f['uncertified_applied']} uncertified gains applied** in "
         f"{f['control_steps']:,} control steps; {f['settled']}/{f['runs']} runs settled"),
        ("Long run", f"{run['steps']:,} learner-only steps, history {run['history']}",
         f"{run['rules']} rules; RSS {run['rss_start_mb']:.1f} MB after warm-up, "
         f"{run['rss_peak_mb']:.1f} MB peak (growth {run['rss_growth_mb']:.2f} MB); "
         f"learner storage {run['learner_kb']:.1f} kB; traced peak {traced}; "
         f"{run['steps_per_s']:,.0f} steps/s"),
        ("RLS health", f"{spd['steps']:,} RLS steps (forgetting {spd['forgetting']}), "
         f"{spd['checks']} eigenvalue checks",
         f"min eigenvalue {spd['min_eig']:.2e} > 0, {spd['asymmetric']} asymmetric, "
         f"{spd['invariant_violations']} granule-invariant violations"),
        ("Kill and resume", f"SIGKILL after {k['stored_before_resume']} of {k['runs']} runs, "
         "then re-run", f"{k['rows']} rows, {k['distinct_keys']} distinct keys: {k['lost']} "
         f"lost, {k['duplicated']} duplicated"),
    ]
    lines = ["| Check | Tried | Outcome |", "|---|---|---|"]
    lines += [f"| {a} | {b_} | {c} |" for a, b_, c in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--long-run", type=Path, default=None,
                        help="JSON written by benchmarks/long_run.py --json (else run it)")
    parser.add_argument("--steps", type=int, default=1_000_000, help="steps of the long run")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    res: dict[str, Any] = {"bad_inputs": bad_inputs(), "solver_faults": solver_faults(args.seeds),
                           "kill_resume": kill_and_resume()}
    if args.long_run is not None:
        res["long_run"] = json.loads(args.long_run.read_text())
    else:
        import long_run

        res["long_run"] = long_run.main(["--steps", str(args.steps)])
    text = table(res)
    res["seconds"] = time.perf_counter() - t0
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "reliability.json").write_text(json.dumps(res, indent=2, default=str))
    (args.out / "reliability.md").write_text(
        "<!-- written by `python benchmarks/reliability_table.py`; do not edit -->\n\n"
        + text + "\n")
    print(text)
    return res


if __name__ == "__main__":
    main(sys.argv[1:])
