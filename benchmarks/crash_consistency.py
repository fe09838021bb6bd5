"""Crash consistency of the study store under SIGKILL, concurrent readers and writers.

Runs ``kill_campaign`` of ``tests/test_study_crash.py`` at scale: `efuzzy run` of a study
with ``history = true`` is killed with SIGKILL at random points (``--kills`` times), a second
`efuzzy run` joins some attempts on the same folder, an `efuzzy report` loop reads the folder
throughout, and each round ends with a resume that must exit 0. Then every folder is
checked: rows lost, duplicated or foreign, unreadable Parquet files, temporary files left
behind, quarantined parts. Only the command line and the files it writes are used.

::

    python -m benchmarks.crash_consistency                 # 50 kills (~5 min on 2 cores)
    python -m benchmarks.crash_consistency --kills 200 --json out.json
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _campaign():
    spec = importlib.util.spec_from_file_location("test_study_crash",
                                                  ROOT / "tests" / "test_study_crash.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.kill_campaign


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--kills", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--runs", type=int, default=16, help="runs of the study")
    parser.add_argument("--steps", type=int, default=400, help="steps of each run")
    parser.add_argument("--second-writer", type=float, default=0.3,
                        help="probability that a second `efuzzy run` joins an attempt")
    parser.add_argument("--json", type=Path, default=None, help="also write the counts here")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        res = _campaign()(Path(tmp), args.kills, args.seed, args.runs, args.steps,
                          args.second_writer)
    res["wall_s"] = round(time.perf_counter() - start, 1)
    res["resume_codes"] = {str(k): v for k, v in res["resume_codes"].items()}
    res["reports"] = {str(k): v for k, v in res["reports"].items()}
    text = json.dumps(res, indent=2)
    print(text)
    if args.json:
        args.json.write_text(text + "\n")
    ok = (res["lost"] == res["duplicated"] == res["foreign"] == res["failed"] == 0
          and not res["unreadable"] and not res["left_behind"] and not res["quarantined"]
          and set(res["resume_codes"]) == {"0"} and set(res["reports"]) <= {"0"})
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
