"""Study-file fuzzing: does every study that loads run, and does every figure it lists draw?

Mutates valid studies (those of ``tests/test_fuzz.py`` plus closed-loop and prediction
studies with figures, pivots, initial states, references and bands) with the same random
edits as the fuzz tests, derandomised. Each mutated study is loaded; one that loads and is
small (at most ``--max-runs`` runs of at most ``--max-steps`` steps) is run serially and
reported. Counted: studies refused with a ``ConfigError``, anything else escaping the loader,
or the run and report of a study that loaded (must be none), runs ok and failed (with their
errors, grouped), and figures or pivot plots that could not be drawn (must be none: the
loader checks what each figure draws).

::

    python -m benchmarks.study_fuzz                  # 300 studies (~10 min on 2 cores)
    python -m benchmarks.study_fuzz --examples 1000 --json out.json
"""

from __future__ import annotations

import argparse
import collections
import importlib.util
import json
import pickle
import re
import sys
import tempfile
import warnings
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from efuzzy.errors import ConfigError
from efuzzy.study import Study, run_study

ROOT = Path(__file__).resolve().parents[1]

CLOSED = {
    "experiment": "closed-loop", "seeds": [0, 1],
    "params": {"steps": 60, "control": [40, 60], "history": True, "x0": [1.0, 0.0],
               "bands": [0.05, 0.02]},
    "plant": {"name": "henon"}, "learner": {"name": "ss-fbem", "params": {"rho": 0.3}},
    "designer": {"name": "fuzzy-lyapunov"}, "solver": {"name": "clarabel-direct"},
    "grid": [{"zip": [{"params.control": [[40, 60], [45, 60]],
                       "params.setpoint": [[0.1, 0.0], [0.0, 0.0]]}]}],
    "figures": [{"kind": "control-states", "where": {"control": [45, 60]}},
                {"kind": "control-phase"}, {"kind": "metric", "x": "control", "y": "energy"}],
    "report": {"pivot": [{"index": "control", "values": ["energy", "rules"]}]},
}
TRACKING = {
    "experiment": "closed-loop",
    "params": {"steps": 60, "control": [40, 60],
               "reference": {"kind": "sinusoid", "offset": [0.0, 0.0],
                             "amplitude": [0.1, 0.03], "period": 20, "delay": [0, 1]}},
    "plant": {"name": "henon"}, "learner": {"name": "ss-fbem"}, "designer": {"name": "lqr"},
    "grid": {"params.tracking": ["feedforward", "shift"]},
}
PREDICTION = {
    "experiment": "prediction", "params": {"steps": 80, "history": True},
    "plant": {"name": "henon"}, "learner": {"name": "ss-fbem"},
    "grid": {"learner.rho": [0.2, 0.4]},
    "published": {"on": ["rho"], "columns": ["rho", "rules"], "rows": [[0.2, 20], [0.4, 9]]},
    "figures": [{"kind": "phase-portrait", "where": {"rho": 0.2}},
                {"kind": "granules", "by": "rho"}, {"kind": "rule-evolution"}],
}


def _fuzz_module():
    spec = importlib.util.spec_from_file_location("test_fuzz", ROOT / "tests" / "test_fuzz.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _small(study: Study, max_runs: int, max_steps: int) -> bool:
    runs = study.runs()
    return len(runs) <= max_runs and all(
        isinstance(r.config["params"].get("steps"), int) and r.config["params"]["steps"]
        <= max_steps for r in runs)


def campaign(examples: int, max_runs: int, max_steps: int) -> dict[str, Any]:
    fuzz = _fuzz_module()
    valid = [*fuzz.VALID_STUDIES, CLOSED, TRACKING, PREDICTION]
    counts: collections.Counter = collections.Counter()
    errors: collections.Counter = collections.Counter()
    escaped: list[str] = []
    not_drawn: list[str] = []

    @st.composite
    def studies(draw):
        data = pickle.loads(pickle.dumps(draw(st.sampled_from(valid))))
        for _ in range(draw(st.sampled_from([0, 1, 1, 2, 3]))):
            fuzz.mutate(draw, data)
        return data

    @settings(max_examples=examples, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @given(studies())
    def one(data):
        counts["studies"] += 1
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                study = Study.from_dict(data, "fuzz")
        except ConfigError:
            counts["refused"] += 1
            return
        except Exception as exc:  # noqa: BLE001 - the count of what must not happen
            escaped.append(f"{type(exc).__name__}: {exc}")
            return
        counts["loaded"] += 1
        if not _small(study, max_runs, max_steps):
            counts["loaded, too large to run"] += 1
            return
        counts["run"] += 1
        try:
            with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                result = run_study(study, tmp, executor="serial", progress="quiet")
        except Exception as exc:  # noqa: BLE001 - the count of what must not happen
            escaped.append(f"run/report: {type(exc).__name__}: {exc}")
            return
        df = result.results
        counts["runs ok"] += int((df["status"] == "ok").sum())
        counts["runs failed"] += int((df["status"] != "ok").sum())
        for message in df.loc[df["status"] != "ok", "error"]:
            errors[re.sub(r"[-+]?\d[\d.e+-]*", "#", message)[:90]] += 1
        counts["figures listed"] += len(study.figures)
        not_drawn.extend(re.findall(r"figure `[^`]+` not drawn: [^\n]*", result.summary))

    one()
    return {"counts": dict(counts), "escaped": escaped, "not_drawn": not_drawn,
            "run_errors": dict(errors.most_common())}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--examples", type=int, default=300)
    parser.add_argument("--max-runs", type=int, default=8)
    parser.add_argument("--max-steps", type=int, default=600)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    res = campaign(args.examples, args.max_runs, args.max_steps)
    text = json.dumps(res, indent=2)
    print(text)
    if args.json:
        args.json.write_text(text + "\n")
    return 0 if not res["escaped"] and not res["not_drawn"] else 1


if __name__ == "__main__":
    sys.exit(main())
