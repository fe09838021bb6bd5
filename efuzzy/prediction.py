"""One-step prediction of an uncontrolled plant: the experiment of Table 1 (section 4.2).

The plant runs from ``x(0)`` with ``u = 0``; the learner starts empty and sees the stream one
transition at a time. At every step ``k >= 1`` it first predicts ``x~(k+1)`` from ``x(k)``
(a priori, eq. (outest)) and only then learns the transition ``(x(k), u(k), x(k+1))``; at
``k = 0`` no rule exists yet, so it only learns. The error is eq. (rmsee) over
``k = 1 .. k_f``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from ._validation import as_vector, check_int
from .errors import EfuzzyError, ValidationError
from .learner import Learner
from .metrics import rmse
from .plant import Plant
from .plants.adapters import as_plant
from .registry import make
from .study.experiments import build, experiment
from .types import RuleBase

__all__ = ["PredictionResult", "predict_stream", "granule_table", "run_experiment"]


@dataclass(frozen=True)
class PredictionResult:
    """Outcome of :func:`predict_stream`.

    Attributes
    ----------
    metrics : ``{"rules": c, "rmse": eq. (rmsee)}`` after ``k_f`` steps.
    trajectory : one row per ``k = 0 .. k_f``: ``k``, the state ``x1..xn`` = x(k), the input
        ``u1..um``, the a-priori estimate ``est1..estn`` of x(k+1) and its Euclidean
        ``error`` (NaN at k = 0), and ``rules``, the rule count after learning at k.
    rule_base : snapshot of the learner after the last step.
    """

    metrics: dict[str, float]
    trajectory: pd.DataFrame
    rule_base: RuleBase


def predict_stream(
    plant: Plant | str | Any, learner: Learner | str, steps: int = 500, x0: Any = None
) -> PredictionResult:
    """Stream the uncontrolled plant into the learner and score its a-priori predictions.

    Parameters
    ----------
    plant : a :class:`~efuzzy.plant.Plant`, a registry name or a discrete python-control
        system.
    learner : a :class:`~efuzzy.learner.Learner` (it learns in place) or a registry name.
    steps : ``k_f`` (500 in the paper): predictions are scored for ``k = 1 .. k_f``.
    x0 : initial state (default ``plant.x0``).

    Returns
    -------
    PredictionResult
    """
    steps = check_int("steps", steps, 1)
    plant = as_plant(plant)
    learner = make("learner", learner)
    if not isinstance(learner, Learner):
        raise ValidationError(f"learner must be an efuzzy Learner, got {type(learner).__name__}")
    n, m = plant.n_states, plant.n_inputs
    x = plant.x0 if x0 is None else as_vector("x0", x0, n)
    u = np.zeros(m)
    states = np.empty((steps + 1, n))
    estimates = np.full((steps + 1, n), np.nan)
    rules = np.empty(steps + 1, dtype=np.int64)
    for k in range(steps + 1):
        x_next = plant.step(k, x, u)
        if k >= 1:
            estimate = learner.predict_one(x, u)
            if estimate is None:
                raise EfuzzyError(f"learner {type(learner).__name__} gave no estimate at k={k}")
            estimates[k] = estimate
        learner.learn_one(x, u, x_next)
        states[k] = x
        rules[k] = learner.n_rules
        x = x_next
    actual = np.vstack([states[2:], x[None, :]])  # x(k+1) for k = 1 .. k_f
    error = np.full(steps + 1, np.nan)
    error[1:] = np.linalg.norm(actual - estimates[1:], axis=1)
    columns = {"k": np.arange(steps + 1)}
    columns.update({f"x{j + 1}": states[:, j] for j in range(n)})
    columns.update({f"u{j + 1}": np.zeros(steps + 1) for j in range(m)})
    columns.update({f"est{j + 1}": estimates[:, j] for j in range(n)})
    columns.update({"error": error, "rules": rules})
    metrics = {"rules": int(learner.n_rules), "rmse": rmse(actual, estimates[1:])}
    return PredictionResult(metrics, pd.DataFrame(columns), learner.rule_base())


def granule_table(rule_base: RuleBase) -> pd.DataFrame:
    """Granule supports in state coordinates: ``rule``, then ``l1, L1, ..., ln, Ln``."""
    lower = rule_base.lower * rule_base.scale + rule_base.offset
    upper = rule_base.upper * rule_base.scale + rule_base.offset
    columns: dict[str, Any] = {"rule": np.arange(rule_base.n_rules)}
    for j in range(rule_base.n_states):
        columns[f"l{j + 1}"] = lower[:, j]
        columns[f"L{j + 1}"] = upper[:, j]
    return pd.DataFrame(columns)


@experiment(plugins=("plant", "learner"), params={"steps": 500, "history": False})
def run_experiment(config: Mapping[str, Any], seed: int) -> dict[str, Any]:
    """Study experiment ``"prediction"``: Table 1's ``rules`` and ``rmse`` for one config.

    Deterministic (the seed is recorded, not used). With ``history = true`` it also returns
    the artifacts ``trajectory`` (see :class:`PredictionResult`) and ``granules``
    (:func:`granule_table`), which Figures 2-4 are drawn from.
    """
    params = config["params"]
    result = predict_stream(build(config, "plant"), build(config, "learner"), params["steps"])
    out: dict[str, Any] = dict(result.metrics)
    if params["history"]:
        out["trajectory"] = result.trajectory
        out["granules"] = granule_table(result.rule_base)
    return out
