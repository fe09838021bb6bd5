"""Study files: TOML -> a validated, expanded list of runs.

A study names an experiment kind, the plug-ins it uses (by registry name, with parameters),
the experiment's parameters, a declarative grid, seeds, skip rules, reference data, pivot
tables and figures. ``docs/studies.md`` documents the format; :func:`load` validates all of it
and reports every problem at once, each with the closest valid alternative.
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import itertools
import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

from ..errors import ConfigError, EfuzzyError
from ..registry import GROUPS, get, make
from .experiments import ExperimentSpec, resolve

__all__ = ["Run", "Study", "load", "RESERVED_COLUMNS"]

#: Columns every result row carries besides configuration and metrics.
RESERVED_COLUMNS = ("key", "seed", "status", "error", "traceback", "time_s")
_TOP = ("name", "title", "description", "experiment", "seeds", "repetitions", "params",
        "grid", "skip", "reference", "report", "figures", *GROUPS)
_PLUGIN_KEYS = ("name", "params")
_REFERENCE_KEYS = ("label", "source", "on", "columns", "rows")
_REPORT_KEYS = ("pivot",)
_PIVOT_KEYS = ("title", "index", "columns", "values", "aggfunc", "plot", "where")
AGGFUNCS = ("mean", "median", "min", "max", "std", "count", "first")


def _hint(name: str, valid: Iterable[str]) -> str:
    close = difflib.get_close_matches(str(name), list(valid), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _unknown(where: str, given: Mapping, valid: Iterable[str]) -> list[str]:
    valid = list(valid)
    return [f"{where}: unknown key {k!r}{_hint(k, valid)}; valid: {', '.join(valid)}"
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


@dataclass
class Study:
    """A validated study. Build with :func:`load` or :meth:`Study.from_dict`."""

    name: str
    title: str
    description: str
    experiment: str
    spec: ExperimentSpec
    plugins: dict[str, dict[str, Any]]
    params: dict[str, Any]
    grid: list[dict[str, Any]]
    skip: list[dict[str, Any]]
    seeds: list[int]
    reference: dict[str, Any] | None
    pivots: list[dict[str, Any]]
    figures: list[dict[str, Any]]
    source: str = ""
    text: str = ""
    data: dict[str, Any] = field(default_factory=dict, repr=False)
    _runs: list[Run] = field(default_factory=list, repr=False)

    # ------------------------------------------------------------------ build
    @classmethod
    def from_toml(cls, path: str | Path) -> Study:
        """Read and validate a study file."""
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as exc:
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
    def from_dict(cls, data: Mapping[str, Any], source: str = "<study>") -> Study:
        """Validate a parsed study; raise one :class:`ConfigError` listing every problem."""
        problems = _unknown("top level", data, _TOP)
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
        reference = data.get("reference")
        problems += _check_reference(reference)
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
        study = cls(
            name=str(data.get("name", Path(source).stem)), title=str(data.get("title", "")),
            description=str(data.get("description", "")), experiment=name, spec=spec,
            plugins=base, params={**spec.params, **params}, grid=list(grid),
            skip=list(skip), seeds=seeds, reference=reference, pivots=list(pivots),
            figures=list(figures), source=source, data=copy.deepcopy(dict(data)),
        )
        study._runs = study._expand()
        problems = study._check_columns()
        if problems:
            raise ConfigError(_format(source, problems))
        return study

    # ----------------------------------------------------------------- expand
    def runs(self) -> list[Run]:
        """Every run of the study, in grid order (seeds innermost)."""
        return list(self._runs)

    @property
    def config_columns(self) -> list[str]:
        """Flattened configuration column names, in study order."""
        seen: dict[str, None] = {}
        for run in self._runs:
            seen.update(dict.fromkeys(run.columns))
        return list(seen)

    def _check_columns(self) -> list[str]:
        """Reference, pivot and figure entries must name configuration columns."""
        valid = [*self.config_columns, "seed"]

        def bad(where: str, names: Any) -> list[str]:
            names = [names] if isinstance(names, str) else list(names or [])
            wrong = [n for n in names if n not in valid]
            hint = _hint(wrong[0], valid) if wrong else ""
            return [f"{where} column(s) {wrong}{hint} are not configuration columns; valid: "
                    f"{', '.join(valid)}"] if wrong else []

        problems = bad("[reference]: 'on'", self.reference["on"]) if self.reference else []
        for i, pivot in enumerate(self.pivots):
            where = f"[[report.pivot]] #{i + 1}:"
            problems += bad(f"{where} 'index'", pivot["index"])
            problems += bad(f"{where} 'columns'", pivot.get("columns"))
            problems += bad(f"{where} 'where'", pivot.get("where", {}))
        for i, fig in enumerate(self.figures):
            where = f"[[figures]] #{i + 1}:"
            problems += bad(f"{where} 'where'", fig.get("where", {}))
            problems += bad(f"{where} 'by'", fig.get("by"))
            problems += bad(f"{where} 'hue'", fig.get("hue"))
        return problems

    def _expand(self) -> list[Run]:
        configs: list[dict] = []
        seen: set[str] = set()
        for block in self.grid or [{}]:
            for assignment in _combinations(block):
                if any(_matches(rule, assignment, self) for rule in self.skip):
                    continue
                config = self._config(assignment)
                bad = _non_finite(config)
                if bad:
                    raise ConfigError(_format(self.source, [
                        f"{where} = {value!r}: study values must be finite numbers (run keys "
                        "are canonical JSON)" for where, value in bad]))
                text = canonical(config)
                if text not in seen:
                    seen.add(text)
                    configs.append(config)
        problems = _check_instances(configs) + _check_experiment_params(configs, self.spec)
        if problems:
            raise ConfigError(_format(self.source, problems))
        if not configs:
            raise ConfigError(_format(self.source, ["the skip rules leave no run"]))
        names = _column_names(configs)
        runs = []
        for config in configs:
            columns = {names[addr]: _cell(value) for addr, value in _addresses(config)}
            for seed in self.seeds:
                digest = hashlib.sha256(canonical({"config": config, "seed": seed}).encode())
                runs.append(Run(digest.hexdigest()[:16], config, seed, columns))
        return runs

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
        return [f"{where}: key {key!r}: unknown section {section!r}{_hint(section, sections)}; "
                f"valid: {', '.join(sections)}"]
    if section == "params" and spec is not None and fld not in spec.params:
        return [f"{where}: key {key!r}: unknown experiment parameter {fld!r}"
                f"{_hint(fld, spec.params)}; valid: {', '.join(spec.params)}"]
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


def _seeds(data: Mapping[str, Any]) -> tuple[list[int], list[str]]:
    if "seeds" in data and "repetitions" in data:
        return [0], ["top level: give either 'seeds' or 'repetitions', not both"]
    if "repetitions" in data:
        n = data["repetitions"]
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            return [0], [f"top level: 'repetitions' must be an integer >= 1, got {n!r}"]
        return list(range(n)), []
    seeds = data.get("seeds", [0])
    if (not isinstance(seeds, list) or not seeds
            or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)
            or len(set(seeds)) != len(seeds)):
        return [0], [f"top level: 'seeds' must be a non-empty list of distinct integers, "
                     f"got {seeds!r}"]
    return seeds, []


def _check_reference(ref: Any) -> list[str]:
    if ref is None:
        return []
    if not isinstance(ref, Mapping):
        return ["[reference] must be a table"]
    problems = _unknown("[reference]", ref, _REFERENCE_KEYS)
    columns, rows, on = ref.get("columns"), ref.get("rows"), ref.get("on")
    if not isinstance(columns, list) or not all(isinstance(c, str) for c in columns):
        return problems + [f"[reference]: 'columns' must be a list of column names, "
                           f"got {columns!r}"]
    if not isinstance(on, list) or not on or any(c not in columns for c in on):
        problems.append(f"[reference]: 'on' must be a non-empty list of names from 'columns' "
                        f"{columns}, got {on!r}")
    elif len(on) == len(columns):
        problems.append("[reference]: 'columns' needs at least one value column besides 'on'")
    if not isinstance(rows, list) or not rows:
        problems.append(f"[reference]: 'rows' must be a non-empty list of rows, got {rows!r}")
    else:
        for i, row in enumerate(rows):
            if not isinstance(row, list) or len(row) != len(columns):
                problems.append(f"[reference]: row {i + 1} must have {len(columns)} values "
                                f"({', '.join(columns)}), got {row!r}")
    return problems


def _check_pivots(pivots: Any) -> list[str]:
    if not isinstance(pivots, list) or not all(isinstance(p, Mapping) for p in pivots):
        return ["[[report.pivot]] must be an array of tables"]
    problems = []
    for i, pivot in enumerate(pivots):
        where = f"[[report.pivot]] #{i + 1}"
        problems += _unknown(where, pivot, _PIVOT_KEYS)
        for key in ("index", "values"):
            if key not in pivot:
                problems.append(f"{where}: missing required key {key!r}")
        agg = pivot.get("aggfunc", "mean")
        if agg not in AGGFUNCS:
            problems.append(f"{where}: aggfunc {agg!r}{_hint(agg, AGGFUNCS)} is not one of "
                            f"{', '.join(AGGFUNCS)}")
    return problems


def _check_figures(figures: Any) -> list[str]:
    from .report import check_figure

    if not isinstance(figures, list) or not all(isinstance(f, Mapping) for f in figures):
        return ["[[figures]] must be an array of tables"]
    return [p for i, f in enumerate(figures) for p in check_figure(f, f"[[figures]] #{i + 1}")]


def _check_instances(configs: list[dict]) -> list[str]:
    """Instantiate every distinct plug-in configuration through :func:`efuzzy.make`.

    One problem per distinct error, naming the first configuration that raised it and how
    many did.
    """
    failures: dict[tuple[str, str], list[dict]] = {}
    done: set[str] = set()
    for config in configs:
        for group, entry in config["plugins"].items():
            text = canonical([group, entry])
            if text in done:
                continue
            done.add(text)
            if entry["name"] is None:
                failures.setdefault((group, "no plug-in name given (set name = ... or a grid "
                                     f"axis '{group}.name')"), []).append(entry)
                continue
            try:
                make(group, entry["name"], **entry["params"])
            except (EfuzzyError, TypeError, ValueError) as exc:
                failures.setdefault((group, str(exc)), []).append(entry)
    problems = []
    for (group, message), entries in failures.items():
        first = entries[0]
        more = f" (and {len(entries) - 1} more configurations)" if len(entries) > 1 else ""
        problems.append(f"[{group}] {first['name']!r} with params {first['params']}{more}: "
                        f"{message}")
    return problems


def _non_finite(obj: Any, where: str = "") -> list[tuple[str, float]]:
    """Addresses of the NaN and infinite numbers in a configuration."""
    if isinstance(obj, float):
        return [] if obj == obj and abs(obj) != float("inf") else [(where, obj)]
    items = obj.items() if isinstance(obj, Mapping) else enumerate(obj) if isinstance(
        obj, list) else ()
    return [bad for k, v in items for bad in _non_finite(v, f"{where}.{k}" if where else str(k))]


def _check_experiment_params(configs: list[dict], spec: ExperimentSpec) -> list[str]:
    """Type-check every configuration's experiment parameters (grid values included) and
    run the experiment's own ``validate``; one problem per distinct error."""
    failures: dict[str, int] = {}
    done: set[str] = set()
    for config in configs:
        text = canonical(config["params"])
        if text in done:
            continue
        done.add(text)
        found = spec.check_params(config["params"], "[params]")
        if not found and spec.validate is not None:
            try:
                spec.validate(config["params"])
            except EfuzzyError as exc:
                found = [f"[params]: {exc}"]
        for problem in found:
            failures[problem] = failures.get(problem, 0) + 1
    return [p + (f" (in {n} configurations)" if n > 1 else "") for p, n in failures.items()]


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


def _cell(value: Any) -> Any:
    """A configuration value as a flat table cell (lists and tables as JSON text)."""
    return canonical(value) if isinstance(value, (list, dict)) else value
