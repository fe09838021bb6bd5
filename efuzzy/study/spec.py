"""Study files: TOML -> a validated, expanded list of runs.

A study names an experiment kind, the plug-ins it uses (by registry name, with parameters),
the experiment's parameters, a declarative grid, seeds, skip rules, published data, pivot
tables and figures. ``docs/studies.md`` documents the format; :func:`load` validates all of it
and reports every problem at once, each with the closest valid alternative. A study that
loads is a study whose runs can start: every check a run makes before its first step, and
every check a figure makes before it is drawn, has been made.

The figure schema (:data:`FIGURES`: what each ``[[figures]] kind`` takes and reads) lives
here, so validating a study never imports the plotting stack.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

from .._validation import did_you_mean
from ..errors import ConfigError, EfuzzyError
from ..registry import GROUPS, get, make
from .experiments import ExperimentSpec, resolve

__all__ = ["FIGURES", "FigureSchema", "Run", "Runs", "Study", "load", "RESERVED_COLUMNS",
           "STUDY_FILE"]

#: Columns every result row carries besides configuration and metrics.
RESERVED_COLUMNS = ("key", "seed", "status", "error", "traceback", "time_s")
#: The study as run, saved in its output directory beside the results (see
#: :meth:`Study.from_store`).
STUDY_FILE = "study.json"
_TOP = ("name", "title", "description", "experiment", "seeds", "repetitions", "params",
        "grid", "skip", "published", "report", "figures", *GROUPS)
_PLUGIN_KEYS = ("name", "params")
_PUBLISHED_KEYS = ("label", "source", "on", "columns", "rows")
_REPORT_KEYS = ("pivot",)
_PIVOT_KEYS = ("title", "index", "columns", "values", "aggfunc", "plot", "where")
AGGFUNCS = ("mean", "median", "min", "max", "std", "count", "first")


@dataclass(frozen=True)
class FigureSchema:
    """What one ``[[figures]] kind`` takes and what it reads from the runs it selects.

    Attributes
    ----------
    required, optional : its options besides ``kind`` and ``file`` (``where`` selects runs,
        first seed only: a table of column -> value or list of values).
    artifacts : artifact tables it reads from every run it selects.
    params : experiment parameters each selected run must have set (not null).
    """

    required: tuple[str, ...] = ()
    optional: tuple[str, ...] = ("where", "title")
    artifacts: tuple[str, ...] = ()
    params: tuple[str, ...] = ()


#: Figure kinds by name (``[[figures]] kind = ...``); their drawing functions are
#: :data:`efuzzy.study.report.FIGURE_KINDS`.
FIGURES: dict[str, FigureSchema] = {
    "phase-portrait": FigureSchema(artifacts=("trajectory",)),
    "granules": FigureSchema(optional=("where", "by", "title"),
                             artifacts=("granules", "trajectory")),
    "rule-evolution": FigureSchema(optional=("where", "by", "title"),
                                   artifacts=("trajectory",)),
    "metric": FigureSchema(required=("x", "y"), optional=("hue", "where", "title")),
    "control-states": FigureSchema(artifacts=("trajectory",), params=("control",)),
    "control-phase": FigureSchema(artifacts=("trajectory",), params=("control",)),
    "fault-response": FigureSchema(artifacts=("trajectory",), params=("control", "change_at")),
}
#: Options naming one column (all figure options but ``where`` are text).
_COLUMN_OPTIONS = ("by", "hue", "x", "y")


def _unknown(where: str, given: Mapping, valid: Iterable[str]) -> list[str]:
    valid = list(valid)
    return [f"{where}: unknown key {k!r}{did_you_mean(k, valid)}; valid: {', '.join(valid)}"
            for k in given if k not in valid]


def canonical(obj: Any) -> str:
    """Canonical JSON of a configuration (sorted keys, no whitespace)."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


@dataclass(frozen=True)
class Run:
    """One configuration and seed of a study.

    ``config`` is the experiment's input (see :mod:`efuzzy.study.experiments`); ``key`` is the
    first 16 hex digits of the SHA-256 of its canonical JSON with the seed; ``columns`` the
    flattened configuration columns of its result row.
    """

    key: str
    config: dict[str, Any]
    seed: int
    columns: dict[str, Any]


class Runs(Sequence[Run]):
    """Every run of a study, in grid order (seeds innermost), made on demand.

    A study stores its distinct configurations and its seeds only, so loading one with many
    seeds (``repetitions = 1000000``) costs what loading one configuration costs; a
    :class:`Run` and its key are computed when asked for.
    """

    def __init__(self, configs: Sequence[dict], columns: Sequence[dict],
                 seeds: Sequence[int]) -> None:
        self._configs, self._columns, self._seeds = configs, columns, seeds
        # canonical({"config": c, "seed": s}) is this prefix, the seed and "}"
        self._prefix = [f'{{"config":{canonical(c)},"seed":' for c in configs]

    def __len__(self) -> int:
        return len(self._configs) * len(self._seeds)

    def _run(self, i: int, seed: int) -> Run:
        text = f"{self._prefix[i]}{json.dumps(seed)}}}"
        return Run(hashlib.sha256(text.encode()).hexdigest()[:16], self._configs[i], seed,
                   self._columns[i])

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        if index < 0:
            index += len(self)
        if not 0 <= index < len(self):
            raise IndexError(f"run index {index} out of range for {len(self)} runs")
        config, seed = divmod(index, len(self._seeds))
        return self._run(config, self._seeds[seed])

    def __iter__(self) -> Iterator[Run]:
        for i in range(len(self._configs)):
            for seed in self._seeds:
                yield self._run(i, seed)


@dataclass
class Study:
    """A validated study. Build with :func:`load`, :meth:`Study.from_dict` or
    :meth:`Study.from_store`."""

    name: str
    title: str
    description: str
    experiment: str
    spec: ExperimentSpec
    plugins: dict[str, dict[str, Any]]
    params: dict[str, Any]
    grid: list[dict[str, Any]]
    skip: list[dict[str, Any]]
    seeds: Sequence[int]
    published: dict[str, Any] | None
    pivots: list[dict[str, Any]]
    figures: list[dict[str, Any]]
    source: str = ""
    text: str = ""
    data: dict[str, Any] = field(default_factory=dict, repr=False)
    _configs: list[dict[str, Any]] = field(default_factory=list, repr=False)
    _columns: list[dict[str, Any]] = field(default_factory=list, repr=False)
    _lists: set[str] = field(default_factory=set, repr=False)
    _by_key: dict[str, Run] | None = field(default=None, repr=False)

    # ------------------------------------------------------------------ build
    @classmethod
    def from_toml(cls, path: str | Path) -> Study:
        """Read and validate a study file."""
        path = Path(path)
        try:
            text = path.read_text()
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"cannot read study file {str(path)!r}: {exc}") from None
        return cls.from_text(text, str(path))

    @classmethod
    def from_text(cls, text: str, source: str = "<study>") -> Study:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{source}: not valid TOML: {exc}") from None
        study = cls.from_dict(data, source)
        study.text = text
        return study

    @classmethod
    def from_store(cls, out: str | Path) -> Study:
        """The study saved in the output directory ``out`` of ``efuzzy run`` (its
        ``study.json``, and its TOML source ``study.toml`` when present)."""
        path = Path(out) / STUDY_FILE
        if not path.is_file():
            raise ConfigError(f"{str(out)!r} holds no study ({STUDY_FILE} is missing): run "
                              "`efuzzy run STUDY --out DIR` first")
        try:
            data = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ConfigError(f"{str(path)!r} is not a saved study (cannot read it as JSON: "
                              f"{exc}); run the study again into this folder with --force, "
                              "or into another --out") from None
        if not isinstance(data, dict):
            raise ConfigError(f"{str(path)!r} is not a saved study (it holds a JSON "
                              f"{type(data).__name__}, not a table); run the study again into "
                              "this folder with --force, or into another --out")
        study = cls.from_dict(data, str(path))
        toml = Path(out) / "study.toml"
        try:
            study.text = toml.read_text() if toml.is_file() else ""
        except (OSError, UnicodeDecodeError):
            study.text = ""
        return study

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "<study>") -> Study:
        """Validate a parsed study; raise one :class:`ConfigError` listing every problem."""
        if not isinstance(data, Mapping):
            raise ConfigError(f"{source}: a study is a table of keys, got {data!r:.80}")
        problems = _unknown("top level", {k: v for k, v in data.items() if k != "reference"},
                            _TOP)
        if "reference" in data:
            problems.append("[reference] is now called [published] (the published data "
                            "shown side by side with the results): rename the table")
        name = data.get("experiment")
        spec = None
        if not isinstance(name, str):
            problems.append(f"top level: 'experiment' must name an experiment kind, got "
                            f"{name!r}")
        else:
            try:
                spec = resolve(name)
            except ConfigError as exc:
                problems.append(str(exc))
        for key in ("name", "title", "description"):
            if key in data and not isinstance(data[key], str):
                problems.append(f"top level: {key!r} must be text, got {data[key]!r}")
        plugins = {g: data[g] for g in GROUPS if g in data}
        problems += _check_plugins(plugins, spec)
        params = data.get("params", {})
        if not isinstance(params, Mapping):
            problems.append(f"[params] must be a table, got {params!r}")
            params = {}
        elif spec is not None:
            problems += spec.check_params(params, "[params]")
        grid = data.get("grid", [])
        grid = [grid] if isinstance(grid, Mapping) else grid
        problems += _check_grid(grid, spec)
        skip = data.get("skip", [])
        problems += _check_skip(skip, spec)
        seeds, seed_problems = _seeds(data)
        problems += seed_problems
        published = data.get("published")
        problems += _check_published(published)
        report = data.get("report", {})
        if not isinstance(report, Mapping):
            problems.append("[report] must be a table")
            report = {}
        problems += _unknown("[report]", report, _REPORT_KEYS)
        pivots = report.get("pivot", [])
        problems += _check_pivots(pivots)
        figures = data.get("figures", [])
        problems += _check_figures(figures)
        if spec is not None and not problems:
            present = set(plugins) | {k.split(".")[0] for b in grid for k in _axis_keys(b)}
            for group in spec.plugins:
                if group not in present:
                    problems.append(f"experiment {name!r} needs a [{group}] section "
                                    f"(name = ...) or a grid axis '{group}.name'")
        if problems:
            raise ConfigError(_format(source, problems))
        base = {g: {"name": s.get("name"), "params": dict(s.get("params", {}))}
                for g, s in plugins.items()}
        study_name = data.get("name", Path(source).stem)
        saved = {"name": study_name, **copy.deepcopy(dict(data))}
        study = cls(
            name=study_name, title=data.get("title", ""),
            description=data.get("description", ""), experiment=name, spec=spec,
            plugins=base, params={**spec.params, **params}, grid=list(grid),
            skip=list(skip), seeds=seeds, published=published, pivots=list(pivots),
            figures=list(figures), source=source, data=saved,
        )
        problems = study._expand()
        if not problems:
            problems = study._check_columns() or study._check_selections()
        if problems:
            raise ConfigError(_format(source, problems))
        return study

    # ----------------------------------------------------------------- expand
    def runs(self) -> Runs:
        """Every run of the study, in grid order (seeds innermost)."""
        return Runs(self._configs, self._columns, self.seeds)

    def run(self, key: str) -> Run:
        """The run of ``key`` (a :class:`KeyError` if the study has none)."""
        if self._by_key is None:
            self._by_key = {r.key: r for r in self.runs()}
        return self._by_key[key]

    @property
    def config_columns(self) -> list[str]:
        """Flattened configuration column names, in study order."""
        seen: dict[str, None] = {}
        for columns in self._columns:
            seen.update(dict.fromkeys(columns))
        return list(seen)

    @property
    def varying_columns(self) -> list[str]:
        """The configuration columns whose value differs between configurations."""
        return [c for c in self.config_columns
                if len({canonical(cols.get(c)) for cols in self._columns}) > 1]

    def accepted(self, column: str, want: Any) -> list[Any]:
        """The cells of ``column`` that a ``where`` condition ``column = want`` accepts.

        ``want`` is one value or a list of values ("any of"). For a column whose values are
        lists (``control = [500, 600]``, stored as JSON text), a list is one value when the
        study has that value, else a list of candidate values.
        """
        if column in self._lists and not (
            isinstance(want, list) and _cell(want) not in {c.get(column) for c in self._columns}
        ):
            return [_cell(want)]
        return [_cell(w) for w in (want if isinstance(want, list) else [want])]

    def matching(self, where: Mapping[str, Any] | None) -> list[int]:
        """Indices of the configurations matching ``where`` (the ``seed`` condition apart)."""
        conditions = {c: self.accepted(c, w) for c, w in (where or {}).items() if c != "seed"}
        return [i for i, cols in enumerate(self._columns)
                if all(cols.get(c) in cells for c, cells in conditions.items())]

    def _check_columns(self) -> list[str]:
        """Published, pivot and figure entries must name configuration columns."""
        valid = [*self.config_columns, "seed"]

        def bad(where: str, names: Any) -> list[str]:
            names = [names] if isinstance(names, str) else list(names or [])
            wrong = [n for n in names if n not in valid]
            hint = did_you_mean(wrong[0], valid) if wrong else ""
            return [f"{where} column(s) {wrong}{hint} are not configuration columns; valid: "
                    f"{', '.join(valid)}"] if wrong else []

        problems = bad("[published]: 'on'", self.published["on"]) if self.published else []
        if self.published and not problems:
            problems = self._check_published_keys()
        for i, pivot in enumerate(self.pivots):
            where = f"[[report.pivot]] #{i + 1}:"
            problems += bad(f"{where} 'index'", pivot["index"])
            problems += bad(f"{where} 'columns'", pivot.get("columns"))
            problems += bad(f"{where} 'where'", pivot.get("where", {}))
        for i, fig in enumerate(self.figures):
            where = f"[[figures]] #{i + 1}:"
            problems += bad(f"{where} 'where'", fig.get("where", {}))
            for option in ("by", "hue", "x"):
                problems += bad(f"{where} {option!r}", fig.get(option))
        return problems

    def _check_published_keys(self) -> list[str]:
        """The published rows' ``on`` values are of the kind (number, text, boolean) of the
        configuration column they are matched with."""
        problems = []
        ref = self.published
        for col in ref["on"]:
            have = {_kind(cols.get(col)) for cols in self._columns} if col != "seed" else {
                "number"}
            if not have <= {"number", "text", "boolean"}:
                problems.append(f"[published]: 'on' column {col!r} holds lists or nulls in the "
                                "study; join on columns of numbers, text or booleans")
                continue
            i = ref["columns"].index(col)
            wrong = [row[i] for row in ref["rows"] if _kind(row[i]) not in have]
            if wrong:
                problems.append(f"[published]: the {col!r} values {wrong} are not of the kind "
                                f"of the study's {col!r} values ({', '.join(sorted(have))})")
        return problems

    def _check_selections(self) -> list[str]:
        """Every pivot and figure selects at least one run, and every figure finds what it
        draws in each run it selects."""
        problems = []
        for i, pivot in enumerate(self.pivots):
            problems += self._check_where(f"[[report.pivot]] #{i + 1}", pivot.get("where"))
        for i, fig in enumerate(self.figures):
            where = f"[[figures]] #{i + 1} ({fig['kind']})"
            found = self._check_where(where, fig.get("where"))
            problems += found or self._check_drawable(where, fig)
        return problems

    def _check_where(self, where: str, condition: Mapping[str, Any] | None) -> list[str]:
        condition = condition or {}
        found = bool(self.matching(condition))
        if found and "seed" in condition:
            wanted = condition["seed"]
            found = any(s in self.seeds for s in (wanted if isinstance(wanted, list)
                                                  else [wanted]))
        if found:
            return []
        values = {c: sorted({str(cols.get(c)) for cols in self._columns})
                  for c in condition if c != "seed"}
        seeds = f", the seeds {_short_list(self.seeds)}" if "seed" in condition else ""
        return [f"{where}: where = {dict(condition)} selects no run; the values of those "
                f"columns are {values}{seeds}"]

    def _check_drawable(self, where: str, fig: Mapping[str, Any]) -> list[str]:
        schema = FIGURES[fig["kind"]]
        problems = []
        chosen = [self._configs[i] for i in self.matching(fig.get("where"))]
        for name in schema.params:
            if name not in self.spec.params:
                problems.append(f"{where}: this figure needs the experiment parameter "
                                f"{name!r}, which experiment {self.experiment!r} does not have")
                continue
            unset = [c for c in chosen if c["params"][name] is None]
            if unset:
                problems.append(f"{where}: this figure needs [params] {name} to be set in the "
                                f"runs it draws; it is null in {len(unset)} of them")
        if schema.artifacts and self.spec.artifacts is not None:
            lacking = [c for c in chosen
                       if not set(schema.artifacts) <= set(self.spec.artifacts(c["params"]))]
            if lacking:
                problems.append(
                    f"{where}: this figure draws the runs' {' and '.join(schema.artifacts)} "
                    f"tables, which experiment {self.experiment!r} does not store for "
                    f"{len(lacking)} of the runs it selects (set [params] history = true)")
        return problems

    def _expand(self) -> list[str]:
        """Fill in the distinct configurations; the problems found on the way."""
        configs: list[dict] = []
        seen: set[str] = set()
        for block in self.grid or [{}]:
            for assignment in _combinations(block):
                if any(_matches(rule, assignment, self) for rule in self.skip):
                    continue
                config = self._config(assignment)
                bad = _non_finite(config)
                if bad:
                    return [f"{where} = {value!r}: study values must be finite numbers (run "
                            "keys are canonical JSON)" for where, value in bad]
                text = canonical(config)
                if text not in seen:
                    seen.add(text)
                    configs.append(config)
        if not configs:
            return ["the skip rules leave no run"]
        names = _column_names(configs)
        self._configs = configs
        self._columns = [{names[addr]: _cell(value) for addr, value in _addresses(config)}
                         for config in configs]
        self._lists = {names[addr] for config in configs for addr, value in _addresses(config)
                       if isinstance(value, list)}
        failed, problems = _check_instances(configs)
        return problems + self._check_experiment(
            [i for i, c in enumerate(configs) if canonical(c["plugins"]) not in failed])

    def _check_experiment(self, indices: list[int]) -> list[str]:
        """Type-check every configuration's experiment parameters (grid values included) and
        run the experiment's own ``validate`` on those whose plug-ins could be built; one
        problem per distinct error, naming the first configuration that raised it."""
        failures: dict[str, list[int]] = {}
        for i, config in enumerate(self._configs):
            for problem in self.spec.check_params(config["params"], "[params]"):
                failures.setdefault(problem, []).append(i)
        if not failures and self.spec.validate is not None:
            seeds = self.seeds if isinstance(self.seeds, range) else sorted(self.seeds)
            for i in indices:
                try:
                    self.spec.validate(self._configs[i], seeds)
                except (EfuzzyError, TypeError, ValueError) as exc:
                    message = str(exc) if isinstance(exc, EfuzzyError) else (
                        f"{type(exc).__name__}: {exc}")
                    failures.setdefault(f"[params]: {message}", []).append(i)
        varying = self.varying_columns
        problems = []
        for message, where in failures.items():
            label = ", ".join(f"{c}={self._columns[where[0]].get(c)}" for c in varying
                              if c in self._columns[where[0]])
            more = f" and {len(where) - 1} more" if len(where) > 1 else ""
            problems.append(message + (f" (configuration {label}{more})" if label else ""))
        return problems

    def _config(self, assignment: Mapping[str, Any]) -> dict[str, Any]:
        plugins = copy.deepcopy(self.plugins)
        params = copy.deepcopy(self.params)
        for key, value in assignment.items():
            section, _, fld = key.partition(".")
            if section == "params":
                params[fld] = copy.deepcopy(value)
            elif fld == "name":
                plugins.setdefault(section, {"name": None, "params": {}})["name"] = value
            else:
                plugins.setdefault(section, {"name": None, "params": {}})["params"][fld] = (
                    copy.deepcopy(value))
        return {"experiment": self.experiment,
                "plugins": {g: plugins[g] for g in GROUPS if g in plugins}, "params": params}

    def value(self, config: Mapping[str, Any], key: str) -> Any:
        """The value at grid address ``key`` ("learner.rho", "designer.name", "params.x")."""
        section, _, fld = key.partition(".")
        if section == "params":
            return config["params"].get(fld)
        entry = config["plugins"].get(section)
        if entry is None:
            return None
        return entry["name"] if fld == "name" else entry["params"].get(fld)


def load(path: str | Path) -> Study:
    """Read, validate and expand a study file (see ``docs/studies.md``)."""
    return Study.from_toml(path)


# ---------------------------------------------------------------- validation
def _format(source: str, problems: list[str]) -> str:
    head = f"{source}: {len(problems)} problem{'s' if len(problems) > 1 else ''}"
    return head + "".join(f"\n  - {p}" for p in problems)


def _check_plugins(plugins: Mapping[str, Any], spec: ExperimentSpec | None) -> list[str]:
    problems = []
    for group, section in plugins.items():
        where = f"[{group}]"
        if spec is not None and group not in spec.groups:
            problems.append(f"{where}: experiment uses only {', '.join(spec.groups)} "
                            f"plug-ins; remove this section")
            continue
        if not isinstance(section, Mapping):
            problems.append(f"{where} must be a table with 'name' and 'params'")
            continue
        problems += [f"{p}; plug-in parameters go under [{group}.params]"
                     for p in _unknown(where, section, _PLUGIN_KEYS)]
        if "name" in section:
            problems += _check_name(group, section["name"], where)
        if not isinstance(section.get("params", {}), Mapping):
            problems.append(f"{where}: 'params' must be a table, got {section['params']!r}")
    return problems


def _check_name(group: str, name: Any, where: str) -> list[str]:
    try:
        get(group, name)
    except EfuzzyError as exc:
        return [f"{where}: {exc}"]
    return []


def _check_address(key: str, where: str, spec: ExperimentSpec | None) -> list[str]:
    section, dot, fld = key.partition(".")
    sections = ("params", *(spec.groups if spec else GROUPS))
    if not dot or not fld:
        return [f"{where}: key {key!r} must be 'group.name', 'group.<param>' or "
                f"'params.<name>' with group one of {', '.join(sections[1:])}"]
    if section not in sections:
        return [f"{where}: key {key!r}: unknown section {section!r}"
                f"{did_you_mean(section, sections)}; valid: {', '.join(sections)}"]
    if section == "params" and spec is not None and fld not in spec.params:
        return [f"{where}: key {key!r}: unknown experiment parameter {fld!r}"
                f"{did_you_mean(fld, spec.params)}; valid: {', '.join(spec.params)}"]
    return []


def _axis_keys(block: Mapping[str, Any]) -> list[str]:
    keys = [k for k in block if k != "zip"]
    for group in block.get("zip", []):
        if isinstance(group, Mapping):
            keys += list(group)
    return keys


def _check_grid(grid: Any, spec: ExperimentSpec | None) -> list[str]:
    if not isinstance(grid, list) or not all(isinstance(b, Mapping) for b in grid):
        return ["[grid] must be a table or an array of tables ([[grid]])"]
    problems = []
    for i, block in enumerate(grid):
        where = "[grid]" if len(grid) == 1 else f"[[grid]] #{i + 1}"
        zips = block.get("zip", [])
        if not isinstance(zips, list) or not all(isinstance(z, Mapping) for z in zips):
            problems.append(f"{where}: 'zip' must be an array of tables ([[grid.zip]])")
            continue
        keys = _axis_keys(block)
        for key in {k for k in keys if keys.count(k) > 1}:
            problems.append(f"{where}: key {key!r} is varied more than once")
        tables = [(where, {k: v for k, v in block.items() if k != "zip"})]
        tables += [(f"{where} zip #{j + 1}", z) for j, z in enumerate(zips)]
        for twhere, table in tables:
            for key, values in table.items():
                problems += _check_address(key, twhere, spec)
                if not isinstance(values, list) or not values:
                    problems.append(f"{twhere}: {key!r} must be a non-empty list of values, "
                                    f"got {values!r}")
                elif key.endswith(".name"):
                    for value in values:
                        problems += _check_name(key.split(".")[0], value, f"{twhere}: {key!r}")
        for j, z in enumerate(zips):
            lengths = {k: len(v) for k, v in z.items() if isinstance(v, list)}
            if len(set(lengths.values())) > 1:
                problems.append(f"{where} zip #{j + 1}: zipped lists must have equal lengths, "
                                f"got {lengths}")
    return problems


def _check_skip(skip: Any, spec: ExperimentSpec | None) -> list[str]:
    if not isinstance(skip, list) or not all(isinstance(r, Mapping) for r in skip):
        return ["[[skip]] must be an array of tables"]
    problems = []
    for i, rule in enumerate(skip):
        where = f"[[skip]] #{i + 1}"
        conditions = [k for k in rule if k != "reason"]
        if not conditions:
            problems.append(f"{where}: a skip rule needs at least one condition")
        for key in conditions:
            problems += _check_address(key, where, spec)
    return problems


def _seeds(data: Mapping[str, Any]) -> tuple[Sequence[int], list[str]]:
    if "seeds" in data and "repetitions" in data:
        return [0], ["top level: give either 'seeds' or 'repetitions', not both"]
    if "repetitions" in data:
        n = data["repetitions"]
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            return [0], [f"top level: 'repetitions' must be an integer >= 1, got {n!r}"]
        return range(n), []
    seeds = data.get("seeds", [0])
    if (not isinstance(seeds, list) or not seeds
            or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)
            or len(set(seeds)) != len(seeds)):
        return [0], [f"top level: 'seeds' must be a non-empty list of distinct integers, "
                     f"got {seeds!r}"]
    return seeds, []


def _check_published(ref: Any) -> list[str]:
    if ref is None:
        return []
    if not isinstance(ref, Mapping):
        return ["[published] must be a table"]
    problems = _unknown("[published]", ref, _PUBLISHED_KEYS)
    columns, rows, on = ref.get("columns"), ref.get("rows"), ref.get("on")
    for key in ("label", "source"):
        if key in ref and not isinstance(ref[key], str):
            problems.append(f"[published]: {key!r} must be text, got {ref[key]!r}")
    if not isinstance(columns, list) or not all(isinstance(c, str) for c in columns):
        return problems + [f"[published]: 'columns' must be a list of column names, "
                           f"got {columns!r}"]
    if not isinstance(on, list) or not on or any(c not in columns for c in on):
        problems.append(f"[published]: 'on' must be a non-empty list of names from 'columns' "
                        f"{columns}, got {on!r}")
    elif len(on) == len(columns):
        problems.append("[published]: 'columns' needs at least one value column besides 'on'")
    if not isinstance(rows, list) or not rows:
        problems.append(f"[published]: 'rows' must be a non-empty list of rows, got {rows!r}")
    else:
        for i, row in enumerate(rows):
            if not isinstance(row, list) or len(row) != len(columns):
                problems.append(f"[published]: row {i + 1} must have {len(columns)} values "
                                f"({', '.join(columns)}), got {row!r}")
    return problems


def _names(value: Any, required: bool) -> bool:
    """Whether ``value`` is a column name or a non-empty list of distinct names (or absent,
    when not ``required``)."""
    if value is None:
        return not required
    if isinstance(value, str):
        return True
    return (isinstance(value, list) and bool(value) and all(isinstance(v, str) for v in value)
            and len(set(value)) == len(value))


def _as_list(value: Any) -> list[str]:
    return [] if value is None else [value] if isinstance(value, str) else list(value)


def _check_pivots(pivots: Any) -> list[str]:
    if not isinstance(pivots, list) or not all(isinstance(p, Mapping) for p in pivots):
        return ["[[report.pivot]] must be an array of tables"]
    problems = []
    for i, pivot in enumerate(pivots):
        where = f"[[report.pivot]] #{i + 1}"
        problems += _unknown(where, pivot, _PIVOT_KEYS)
        found = [f"{where}: missing required key {key!r}" for key in ("index", "values")
                 if key not in pivot]
        for key, required in (("index", True), ("columns", False), ("values", True)):
            if key in pivot and not _names(pivot[key], required):
                found.append(f"{where}: {key!r} must be a column name or a non-empty list of "
                             f"distinct names, got {pivot[key]!r}")
        if not found:
            both = set(_as_list(pivot["index"])) & set(_as_list(pivot.get("columns")))
            if both:
                found.append(f"{where}: {sorted(both)} cannot be both 'index' and 'columns'")
        agg = pivot.get("aggfunc", "mean")
        if not isinstance(agg, str) or agg not in AGGFUNCS:
            found.append(f"{where}: aggfunc {agg!r}{did_you_mean(agg, AGGFUNCS)} is not one "
                         f"of {', '.join(AGGFUNCS)}")
        if not isinstance(pivot.get("where", {}), Mapping):
            found.append(f"{where}: 'where' must be a table of column = value (or list of "
                         f"values), got {pivot['where']!r}")
        if not isinstance(pivot.get("plot", True), bool):
            found.append(f"{where}: 'plot' must be true or false, got {pivot['plot']!r}")
        if not isinstance(pivot.get("title", ""), str):
            found.append(f"{where}: 'title' must be text, got {pivot['title']!r}")
        problems += found
    return problems


def _check_figure(entry: Mapping[str, Any], where: str) -> list[str]:
    """Problems with one ``[[figures]]`` entry, on its own."""
    kind = entry.get("kind")
    if not isinstance(kind, str) or kind not in FIGURES:
        return [f"{where}: unknown figure kind {kind!r}{did_you_mean(kind, FIGURES)}; "
                f"valid: {', '.join(FIGURES)}"]
    schema = FIGURES[kind]
    problems = _unknown(where, entry, ("kind", "file", *schema.required, *schema.optional))
    problems += [f"{where}: figure kind {kind!r} needs {k!r}" for k in schema.required
                 if k not in entry]
    file = entry.get("file", "")
    if not isinstance(file, str) or "/" in file or (file and not file.endswith(".png")):
        problems.append(f"{where}: 'file' must be a bare file name ending in .png, got {file!r}")
    if not isinstance(entry.get("where", {}), Mapping):
        problems.append(f"{where}: 'where' must be a table of column = value (or list of "
                        f"values), got {entry['where']!r}")
    for option in (*_COLUMN_OPTIONS, "title"):
        if option in entry and not isinstance(entry[option], str):
            what = "text" if option == "title" else "one column name"
            problems.append(f"{where}: {option!r} must be {what}, got {entry[option]!r}")
    return problems


def _check_figures(figures: Any) -> list[str]:
    if not isinstance(figures, list) or not all(isinstance(f, Mapping) for f in figures):
        return ["[[figures]] must be an array of tables"]
    return [p for i, f in enumerate(figures) for p in _check_figure(f, f"[[figures]] #{i + 1}")]


def _check_instances(configs: list[dict]) -> tuple[set[str], list[str]]:
    """Instantiate every distinct plug-in configuration through :func:`efuzzy.make`.

    Returns the canonical ``plugins`` of the configurations that failed, and one problem per
    distinct error, naming the first configuration that raised it and how many did.
    """
    failures: dict[tuple[str, str], list[dict]] = {}
    broken: dict[str, bool] = {}
    failed: set[str] = set()
    for config in configs:
        for group, entry in config["plugins"].items():
            text = canonical([group, entry])
            if text not in broken:
                broken[text] = True
                if entry["name"] is None:
                    failures.setdefault((group, "no plug-in name given (set name = ... or a "
                                         f"grid axis '{group}.name')"), []).append(entry)
                    continue
                try:
                    make(group, entry["name"], **entry["params"])
                    broken[text] = False
                except (EfuzzyError, TypeError, ValueError) as exc:
                    failures.setdefault((group, str(exc)), []).append(entry)
            if broken[text]:
                failed.add(canonical(config["plugins"]))
    problems = []
    for (group, message), entries in failures.items():
        first = entries[0]
        more = f" (and {len(entries) - 1} more configurations)" if len(entries) > 1 else ""
        problems.append(f"[{group}] {first['name']!r} with params {first['params']}{more}: "
                        f"{message}")
    return failed, problems


def _non_finite(obj: Any, where: str = "") -> list[tuple[str, float]]:
    """Addresses of the NaN and infinite numbers in a configuration."""
    if isinstance(obj, float):
        return [] if obj == obj and abs(obj) != float("inf") else [(where, obj)]
    items = obj.items() if isinstance(obj, Mapping) else enumerate(obj) if isinstance(
        obj, list) else ()
    return [bad for k, v in items for bad in _non_finite(v, f"{where}.{k}" if where else str(k))]


# ----------------------------------------------------------------- expansion
def _combinations(block: Mapping[str, Any]) -> Iterable[dict[str, Any]]:
    axes: list[list[dict[str, Any]]] = [
        [{key: v} for v in values] for key, values in block.items() if key != "zip"
    ]
    for group in block.get("zip", []):
        keys = list(group)
        rows = zip(*group.values(), strict=True)
        axes.append([dict(zip(keys, vals, strict=True)) for vals in rows])
    for combo in itertools.product(*axes):
        merged: dict[str, Any] = {}
        for part in combo:
            merged.update(part)
        yield merged


def _matches(rule: Mapping[str, Any], assignment: Mapping[str, Any], study: Study) -> bool:
    """Whether a configuration satisfies every condition of a skip rule."""
    config = study._config(assignment)
    for key, want in rule.items():
        if key == "reason":
            continue
        have = study.value(config, key)
        if have not in (want if isinstance(want, list) else [want]):
            return False
    return True


def _addresses(config: Mapping[str, Any]) -> list[tuple[tuple[str, str], Any]]:
    out: list[tuple[tuple[str, str], Any]] = []
    for group, entry in config["plugins"].items():
        out.append(((group, "name"), entry["name"]))
        out += [((group, k), v) for k, v in entry["params"].items()]
    out += [(("params", k), v) for k, v in config["params"].items()]
    return out


def _column_names(configs: list[dict]) -> dict[tuple[str, str], str]:
    """Column name of each configuration address: the bare name where unambiguous."""
    addrs: dict[tuple[str, str], None] = {}
    for config in configs:
        addrs.update(dict.fromkeys(a for a, _ in _addresses(config)))
    fields = [f for s, f in addrs if f != "name"]
    reserved = set(RESERVED_COLUMNS) | set(GROUPS) | {"params"}
    names = {}
    for section, fld in addrs:
        if fld == "name":
            names[(section, fld)] = section
        elif fields.count(fld) == 1 and fld not in reserved:
            names[(section, fld)] = fld
        else:
            names[(section, fld)] = f"{section}.{fld}"
    return names


def _kind(value: Any) -> str:
    """What a published ``on`` value is compared as."""
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, (int, float)):
        return "number"
    return "text" if isinstance(value, str) else "list or null"


def _short_list(values: Sequence[Any], limit: int = 10) -> str:
    shown = ", ".join(map(str, values[:limit]))
    return f"[{shown}{', ...' if len(values) > limit else ''}]"


def _cell(value: Any) -> Any:
    """A configuration value as a flat table cell (lists and tables as JSON text)."""
    return canonical(value) if isinstance(value, (list, dict)) else value
