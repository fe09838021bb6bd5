"""The ``efuzzy`` command line.

::

    efuzzy run STUDY --out DIR [--executor auto|serial|process|dask-local|dask://HOST:PORT]
                               [--workers N] [--quiet] [--force]
    efuzzy report DIR
    efuzzy learn LOG --out DIR [--learner NAME] [--param KEY=VALUE ...]
                               [--on-invalid raise|skip] [--setpoint JSON]
                               [--designer NAME [--designer-param KEY=VALUE ...]]
                               [--solver NAME] [--input-limits JSON]
    efuzzy plugins

``run`` prints the study's main table (side by side with its published data) on stdout and
its progress on stderr. ``learn`` learns from a recorded log of ``k, x1..xn, u1..um``
(:func:`efuzzy.logs.learn_log`), writes the metrics, figures and saved state to ``--out`` and
prints the metrics; a ``VALUE`` is read as JSON where it parses (``rho=0.3``,
``bounds=[[-1.5,1.5],[-0.5,0.5]]``), else as a string (``coordinates=minmax``). ``plugins``
lists every plug-in with where it comes from, marking
those that failed to load or are unavailable here (with the reason). Exit status: 0 when
every run succeeded, 1 when some failed, 2 for a bad study file or argument.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from collections.abc import Sequence

from .errors import ConfigError, EfuzzyError
from .registry import list_plugins
from .study.experiments import EXPERIMENTS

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
    run.add_argument("--force", action="store_true",
                     help="run even if --out holds the results of another study")
    report = sub.add_parser("report", help="rebuild summary.md and figures from a store")
    report.add_argument("out", help="output directory of an earlier `efuzzy run`")
    learn = sub.add_parser("learn", help="learn from a recorded log (Table 1's protocol)")
    learn.add_argument("log", help="a .parquet or .csv table with columns k, x1..xn, u1..um")
    learn.add_argument("--out", required=True,
                       help="output directory: state/, metrics.json, metrics.md, figures")
    learn.add_argument("--learner", default="ss-fbem", help="learner registry name")
    learn.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                       help="a learner parameter (repeatable)")
    learn.add_argument("--on-invalid", default="raise", choices=("raise", "skip"),
                       help="what an unusable row does (default: raise)")
    learn.add_argument("--setpoint", default=None, metavar="JSON",
                       help="equilibrium x* the learner's coordinates are centred on")
    learn.add_argument("--designer", default=None,
                       help="designer the saved controller designs with (default: none)")
    learn.add_argument("--designer-param", action="append", default=[], metavar="KEY=VALUE",
                       help="a designer parameter (repeatable)")
    learn.add_argument("--solver", default=None, help="solver registry name for the designer")
    learn.add_argument("--input-limits", default=None, metavar="JSON",
                       help="per-input [low, high] pairs of the saved controller")
    sub.add_parser("plugins", help="list every registered plug-in and experiment kind")
    return parser


def _value(text: str) -> object:
    """A command-line value: JSON where it parses, else the string."""
    try:
        return json.loads(text)
    except ValueError:
        return text


def _params(items: list[str], option: str) -> dict[str, object]:
    params = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"{option} must be KEY=VALUE, got {item!r}")
        params[key] = _value(text)
    return params


def _json(text: str | None, option: str) -> object:
    if text is None:
        return None
    try:
        return json.loads(text)
    except ValueError as exc:
        raise ConfigError(f"{option} must be JSON (e.g. [[-2, 2]]), got {text!r}: {exc}") \
            from None


def _learn(args: argparse.Namespace) -> int:
    from .logs import learn_log
    from .registry import make

    designer = None if args.designer is None else make(
        "designer", args.designer, **_params(args.designer_param, "--designer-param"))
    if designer is None and args.designer_param:
        raise ConfigError("--designer-param needs --designer")
    result = learn_log(args.log, args.learner, _params(args.param, "--param"), out=args.out,
                       on_invalid=args.on_invalid, setpoint=_json(args.setpoint, "--setpoint"),
                       designer=designer, solver=args.solver,
                       input_limits=_json(args.input_limits, "--input-limits"))
    print((result.files[-1]).read_text(), end="")
    print(f"wrote {', '.join(str(f) for f in result.files)}", file=sys.stderr)
    return 0


def _print_result(result) -> None:
    from .study.report import markdown_table  # the reporting stack, only when it is used

    print(markdown_table(result.table))
    print(f"\nwrote {', '.join(str(f) for f in result.files)}", file=sys.stderr)


def _status(info) -> str:
    if not info.loaded:
        return f"failed to load: {info.error}"
    return "ok" if info.available else f"unavailable: {info.status.reason}"


def _plugins() -> None:
    rows = [(p.group, p.name, p.origin, p.target, _status(p)) for p in list_plugins()]
    rows += [("experiment", name, "efuzzy (built-in)", target, "ok")
             for name, target in sorted(EXPERIMENTS.items())]
    header = ("group", "name", "origin", "target", "status")
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(4)]
    for row in [header, *rows]:
        print("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=False)) + "  " + row[4])


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``efuzzy`` script; returns the exit status."""
    args = _parser().parse_args(argv)

    def show(message, category, *_args, **_kwargs) -> None:
        print(f"efuzzy {args.command}: warning: {message}", file=sys.stderr)

    try:
        with warnings.catch_warnings():
            warnings.showwarning = show
            return _command(args)
    except EfuzzyError as exc:
        print(f"efuzzy {args.command}: error: {exc}", file=sys.stderr)
        return 2


def _command(args: argparse.Namespace) -> int:
    if args.command == "run":
        from .study.report import run_study  # the reporting stack, only when it is used

        if args.workers is not None and args.workers < 1:
            raise EfuzzyError(f"--workers must be >= 1, got {args.workers}")
        result = run_study(args.study, args.out, executor=args.executor, workers=args.workers,
                           progress="quiet" if args.quiet else "auto", force=args.force)
        _print_result(result)
        return 1 if result.failed else 0
    if args.command == "learn":
        return _learn(args)
    if args.command == "report":
        from .study.report import report

        result = report(args.out)
        _print_result(result)
        return 1 if result.failed else 0
    _plugins()
    return 0


if __name__ == "__main__":
    sys.exit(main())
