"""The ``efuzzy`` command line.

::

    efuzzy run STUDY --out DIR [--executor auto|serial|process|dask-local|dask://HOST:PORT]
                               [--workers N] [--quiet]
    efuzzy report DIR
    efuzzy plugins

``run`` prints the study's main table (side by side with its reference data) on stdout and
its progress on stderr. Exit status: 0 when every run succeeded, 1 when some failed, 2 for a
bad study file or argument.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from .errors import EfuzzyError

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="efuzzy", description="Evolving fuzzy state-space learning and control studies.")
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run or resume a study file")
    run.add_argument("study", help="study file (TOML), e.g. studies/table1.toml")
    run.add_argument("--out", required=True, help="output directory (results store)")
    run.add_argument("--executor", default="auto",
                     help="auto (default), serial, process, dask-local or dask://HOST:PORT")
    run.add_argument("--workers", type=int, default=None,
                     help="processes or Dask workers (default: the usable cores)")
    run.add_argument("-q", "--quiet", action="store_true", help="print no progress")
    report = sub.add_parser("report", help="rebuild summary.md and figures from a store")
    report.add_argument("out", help="output directory of an earlier `efuzzy run`")
    sub.add_parser("plugins", help="list every registered plug-in and experiment kind")
    return parser


def _print_result(result) -> None:
    from .study.report import markdown_table

    print(markdown_table(result.table))
    print(f"\nwrote {', '.join(str(f) for f in result.files)}", file=sys.stderr)


def _plugins() -> None:
    from .registry import list_plugins
    from .study.experiments import EXPERIMENTS

    rows = [(p.group, p.name, p.origin if p.loaded else f"{p.origin} (failed: {p.error})",
             p.target) for p in list_plugins()]
    rows += [("experiment", name, "efuzzy (built-in)", target)
             for name, target in sorted(EXPERIMENTS.items())]
    header = ("group", "name", "origin", "target")
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(3)]
    for row in [header, *rows]:
        print("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=False)) + "  " + row[3])


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``efuzzy`` script; returns the exit status."""
    args = _parser().parse_args(argv)
    try:
        if args.command == "run":
            from .study.runner import run_study

            if args.workers is not None and args.workers < 1:
                raise EfuzzyError(f"--workers must be >= 1, got {args.workers}")
            result = run_study(args.study, args.out, executor=args.executor,
                               workers=args.workers, progress="quiet" if args.quiet else "auto")
            _print_result(result)
            return 1 if result.failed else 0
        if args.command == "report":
            from .study.report import report

            result = report(args.out)
            _print_result(result)
            return 1 if result.failed else 0
        _plugins()
        return 0
    except EfuzzyError as exc:
        print(f"efuzzy {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
