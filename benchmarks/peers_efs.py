"""evolvingfuzzysystems on the one-step streams of ``benchmarks/peers.py``, in its own process.

evolvingfuzzysystems (GPL-3) fails on numpy >= 2, so ``peers.py`` runs this file with the
interpreter of a separate environment holding numpy < 2 and the library; efuzzy is not
installed there and nothing of the library is part of efuzzy. This file needs only the
standard library, numpy and the library itself. Its runs are timed by the benchmarks' one
harness, ``benchmarks/harness.py`` (:func:`interleaved`), which imports only the standard
library: run as a script, this file loads it by path from its own directory.

Usage (what ``peers.py`` does)::

    python peers_efs.py OUT.json < job.json

``job.json``: ``{"k_f": int, "repeats": int, "warmup": bool, "streams": {label: {"states":
[[...]], "bounds": [[min...], [max...]]}}}``. ``OUT.json`` receives ``{"versions": {...},
"results": [{"map", "method", "errors", "rules", "steps", "seconds", "warmup_seconds"} or
{"map", "method", "failed"}]}`` (``steps``: the first timed run's error at each ``k``;
``seconds``: every timed run).

Protocol (that of ``efuzzy.prediction``): one model per state; at ``k = 0`` the models only
learn (``fit`` on the first sample); at every ``k = 1 .. k_f`` each model first predicts
``x~_j(k+1)`` from ``x(k)`` (``predict``) and then learns the transition (``evolve``). The
library's documentation asks for data in [0, 1]: states are min-max scaled with the stream's
range (``bounds``); errors are measured in the original units.
"""

from __future__ import annotations

import functools
import importlib.util
import json
import sys
import warnings
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

#: Table label -> class name in ``evolvingfuzzysystems.eFS``. Every model keeps the
#: library's default hyperparameters.
METHODS = {"ePL-KRLS-DISCO": "ePL_KRLS_DISCO", "eMG": "eMG", "exTS": "exTS"}


def load_harness() -> ModuleType:
    """``benchmarks/harness.py``: imported from the package when this file is part of it,
    else loaded by path from this file's directory (the efs environment has no efuzzy and no
    ``benchmarks`` package on its path)."""
    if __package__:
        return importlib.import_module(f"{__package__}.harness")
    name = "efuzzy_benchmarks_harness"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            name, Path(__file__).resolve().with_name("harness.py"))
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # dataclasses look their module up while building
        spec.loader.exec_module(module)
    return sys.modules[name]


def one_step(cls: type, states: np.ndarray, bounds: np.ndarray, k_f: int
             ) -> tuple[float, list[int], list[float]]:
    """Mean Euclidean a-priori error, eq. (rmsee); the rules of each per-state model; the
    error at each ``k = 1 .. k_f``."""
    low, span = bounds[0], np.where(bounds[1] > bounds[0], bounds[1] - bounds[0], 1.0)
    scaled = (states - low) / span
    models = [cls() for _ in range(states.shape[1])]
    for j, model in enumerate(models):
        model.fit(scaled[0:1], scaled[1:2, j])
    errors = []
    for k in range(1, k_f + 1):
        estimate = np.array([model.predict(scaled[k : k + 1])[0] for model in models])
        for j, model in enumerate(models):
            model.evolve(scaled[k : k + 1], scaled[k + 1 : k + 2, j])
        errors.append(float(np.linalg.norm(states[k + 1] - (low + estimate * span))))
    return sum(errors) / k_f, [int(model.n_rules()) for model in models], errors


class Failed:
    """A run that raised: its message (a failing peer is reported, not fatal)."""

    def __init__(self, exc: Exception) -> None:
        self.message = f"{type(exc).__name__}: {exc}"


def attempt(cls: type, states: np.ndarray, bounds: np.ndarray, k_f: int
            ) -> tuple[float, list[int], list[float]] | Failed:
    """:func:`one_step`, or the :class:`Failed` it raised."""
    try:
        return one_step(cls, states, bounds, k_f)
    except Exception as exc:  # noqa: BLE001 - a failing peer is reported
        return Failed(exc)


def run_job(job: dict[str, Any]) -> dict[str, Any]:
    """Every method on every stream of ``job`` (see the module docstring), timed by the
    harness: the methods interleaved, ``repeats`` runs each after an optional warm-up run."""
    import evolvingfuzzysystems.eFS as efs

    harness = load_harness()
    k_f, repeats, warmup = int(job["k_f"]), int(job["repeats"]), bool(job.get("warmup", True))
    results = []
    for label, stream in job["streams"].items():
        states, bounds = np.array(stream["states"]), np.array(stream["bounds"])
        runs = {method: [functools.partial(attempt, getattr(efs, name), states, bounds, k_f)]
                * repeats for method, name in METHODS.items()}
        for method, timing in harness.interleaved(runs, warmup=warmup).items():
            failed = [r for r in timing.results if isinstance(r, Failed)]
            if failed:
                results.append({"map": label, "method": method, "failed": failed[0].message})
                continue
            error, rules, steps = timing.results[0]
            results.append({"map": label, "method": method,
                            "errors": [r[0] for r in timing.results], "rules": rules,
                            "steps": steps, "seconds": timing.times,
                            "warmup_seconds": timing.first})
    from importlib import metadata

    versions = {name: metadata.version(name) for name in ("evolvingfuzzysystems", "numpy")}
    return {"versions": versions, "results": results}


def main() -> None:
    warnings.simplefilter("ignore")  # the library's numpy deprecation warnings
    job = json.load(sys.stdin)
    with open(sys.argv[1], "w", encoding="utf-8") as out:
        json.dump(run_job(job), out)


if __name__ == "__main__":
    main()
