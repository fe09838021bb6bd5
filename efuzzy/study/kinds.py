"""The built-in experiment kinds: ``"prediction"`` (Table 1) and ``"closed-loop"`` (Table 2).

Each kind drives a public entry point of the core (:func:`efuzzy.prediction.predict_stream`,
:func:`efuzzy.simulate`) from a study configuration (see :mod:`efuzzy.study.experiments` for
the contract) and declares what the study loader must check before any run starts: the
experiment parameters, and every check the run makes before its first step, with the
configuration's plug-ins built (an ``x0`` of the plant's length, a reference the plant can
follow, seeds the noise generator accepts).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from .._validation import check_choice, check_int
from ..loop import ON_INVALID
from ..memberships import BoxGranules
from ..prediction import granule_table, predict_stream
from ..simulation import prepare_simulation, simulate
from .experiments import build, experiment

__all__ = ["prediction", "closed_loop"]


# ------------------------------------------------------------------- prediction
def _check_prediction(config: Mapping[str, Any], seeds: Sequence[int]) -> None:
    """What :func:`predict_stream` checks before its first step (the seed is not used)."""
    params = config["params"]
    check_int("steps", params["steps"], 1)
    check_choice("on_invalid", params["on_invalid"], ON_INVALID)
    build(config, "plant")
    build(config, "learner")


@experiment(plugins=("plant", "learner"),
            params={"steps": 500, "history": False, "on_invalid": "raise"},
            validate=_check_prediction,
            artifacts=lambda params: ("trajectory", "granules") if params["history"] else ())
def prediction(config: Mapping[str, Any], seed: int) -> dict[str, Any]:
    """Study experiment ``"prediction"``: Table 1's ``rules`` and ``rmse`` for one config.

    Deterministic (the seed is recorded, not used). With ``history = true`` it also returns
    the artifacts ``trajectory`` (see :class:`~efuzzy.prediction.PredictionResult`) and
    ``granules`` (:func:`~efuzzy.prediction.granule_table`, for a learner with box granules),
    which Figures 2-4 are drawn from; without it the run keeps no per-step data.
    ``on_invalid = "skip"`` skips and counts missing samples (``skipped``).
    """
    params = config["params"]
    result = predict_stream(build(config, "plant"), build(config, "learner"), params["steps"],
                            history=bool(params["history"]),
                            on_invalid=params["on_invalid"])
    out: dict[str, Any] = dict(result.metrics)
    if params["history"]:
        out["trajectory"] = result.trajectory
        if isinstance(result.rule_base.membership, BoxGranules):
            out["granules"] = granule_table(result.rule_base)
    return out


# ------------------------------------------------------------------ closed loop
def _simulation_arguments(config: Mapping[str, Any], seed: int) -> dict[str, Any]:
    """The arguments of :func:`efuzzy.simulate` for one configuration and seed."""
    p = config["params"]
    return dict(
        plant=build(config, "plant"), learner=build(config, "learner"),
        designer=build(config, "designer"), solver=build(config, "solver"), steps=p["steps"],
        control=p["control"], x0=p["x0"],
        fallback=p["fallback"], unexplored=p["unexplored"], setpoint=p["setpoint"],
        bands=p["bands"], measurement_noise=p["measurement_noise"],
        process_noise=p["process_noise"], seed=seed, on_invalid=p["on_invalid"],
        reference=p["reference"], tracking=p["tracking"], change_at=p["change_at"])


def _check_closed_loop(config: Mapping[str, Any], seeds: Sequence[int]) -> None:
    """What :func:`efuzzy.simulate` checks before its first step
    (:func:`efuzzy.simulation.prepare_simulation`), with the smallest seed ``seeds[0]``."""
    prepare_simulation(**_simulation_arguments(config, seeds[0])).loop.online.close()


@experiment(
    validate=_check_closed_loop,
    artifacts=lambda params: ("trajectory",) if params["history"] else (),
    plugins=("plant", "learner"),
    optional=("designer", "solver"),
    params={
        "steps": 600, "control": [500, 600], "fallback": "relax", "unexplored": "nearest",
        "bands": None,
        "setpoint": None, "x0": None, "measurement_noise": 0.0, "process_noise": 0.0,
        "on_invalid": "raise", "history": False, "reference": None, "tracking": "feedforward",
        "label": None, "change_at": None,
    },
)
def closed_loop(config: Mapping[str, Any], seed: int) -> dict[str, Any]:
    """Study experiment ``"closed-loop"``: Table 2's metrics for one configuration.

    The noise generator is seeded with ``seed``. With ``history = true`` the trajectory is
    returned as an artifact (Figures 5-6 are drawn from it). ``label`` is free text naming
    the scenario in the result table (e.g. a pivot index); the run does not read it.
    ``change_at`` is the step at which the scenario's plant changes (None: it does not); it
    adds the metrics ``recovery_steps``, ``detection_delay`` and ``detections_before_change``
    (:func:`efuzzy.simulate`).
    """
    p = config["params"]
    res = simulate(**_simulation_arguments(config, seed))
    out: dict[str, Any] = dict(res.metrics)
    if p["history"]:
        out["trajectory"] = res.trajectory
    return out
