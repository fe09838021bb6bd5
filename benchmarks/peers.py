"""One-step prediction: efuzzy's learners and the peers a user would pick instead, side by side.

The Table 1 protocol of ``efuzzy.prediction.predict_stream`` on five maps (Henon, Lozi, the
3-D Henon map, Lorenz, and the Ikeda map, which is not a polynomial): the uncontrolled plant
runs from its default ``x(0)`` with ``u = 0``; every method starts empty, learns the
transition at ``k = 0``, and at every ``k = 1 .. k_f`` (``k_f = 500``) first predicts
``x~(k+1)`` from ``x(k)`` (a priori) and only then learns ``(x(k), x(k+1))``. Error: eq.
(rmsee), the mean over ``k = 1 .. k_f`` of ``||x(k+1) - x~(k+1)||``. Cost: wall-clock
microseconds per sample (one learn plus one predict: a whole stream's time over
``k_f + 1``), median over repetitions (methods interleaved), BLAS pinned to one thread, and
its ratio to ss-fbem's median on the same map.
Rules: where the method has rules, after the last sample (per-state models: one count per
state, joined by ``+``). The report also gives the error over the second half of the stream
(after the early transient), SINDy's identified models, and ss-fbem's error across rho.

Run::

    python -m benchmarks.peers               # all: writes benchmarks/results/peers.md
    python -m benchmarks.peers --no-efs      # without evolvingfuzzysystems
    python -m benchmarks.peers --maps henon ikeda --repeats 1 --out /tmp/peers.md

Methods:

* efuzzy: every registered learner that loads (``efuzzy plugins``), by registry name, with
  its registry defaults except where :data:`EFUZZY_TUNING` says otherwise: ss-fbem with
  ``rho = 0.1`` (the paper's finest Table 1 setting); on Lorenz, whose attractor is ~40
  units wide, every learner that takes ``coordinates`` (ss-fbem, ets) works in min-max
  coordinates of the stream's range and sindy uses STLSQ threshold 0.001 (Lorenz's terms
  scale with dt = 0.01 and fall under its default 0.05). :data:`EFUZZY_VARIANTS` adds rows
  for other settings (rls-affine with forgetting 0.9, a memory it settles with in the
  closed loop).
  A learner whose constructor takes ``plant`` is given the plant: an ORACLE, a limit row,
  not a competitor. A learner that does not load or build is listed with the reason. Each
  efuzzy row is checked against ``predict_stream`` (same error, bit for bit).
* River (optional): AMRules, HoeffdingAdaptiveTreeRegressor, KNNRegressor and
  PolynomialExtender | LinearRegression, one model per state, configured as River's
  documentation examples do (see :data:`RIVER_PEERS`).
* pysindy (optional): ``DiscreteSINDy`` with a degree-2 polynomial library, refit on all
  data so far after every sample until ``period = 25`` samples, then every 25 samples; once
  with pysindy's default STLSQ threshold (0.1), once with threshold 0.001.
* evolvingfuzzysystems (optional, GPL-3, needs numpy < 2): ePL-KRLS-DISCO, eMG, exTS run by
  ``benchmarks/peers_efs.py`` in an environment this script builds under ``--cache-dir``
  (``python -m venv`` + pip; never a dependency of efuzzy), or reported as not runnable.

Timing: :func:`benchmarks.harness.interleaved`, in this process and in the
evolvingfuzzysystems worker alike: on each map every method runs ``--repeats`` times, the
order of the methods rotated run by run, after one untimed warm-up run each; a run is a
fresh model (its construction included) on the whole stream.
"""

from __future__ import annotations

import argparse
import functools
import inspect
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any, Protocol

import numpy as np

import efuzzy
from efuzzy.prediction import predict_stream

from .harness import header, interleaved, machine_state, one_thread
from .peers_efs import METHODS as EFS_METHODS

K_F = 500
HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results" / "peers.md"
EFS_WORKER = HERE / "peers_efs.py"
EFS_REQUIREMENTS = ("numpy<2", "evolvingfuzzysystems==0.1.5")
#: ss-fbem's rho on every map, and the ones the sensitivity table adds.
RHO, RHOS = 0.1, (0.05, 0.1, 0.2, 0.3)
#: SINDy refits after every sample until this many have arrived, then every this many.
SINDY_PERIOD = 25
#: The tuned SINDy row's sparsity threshold, and its name.
SINDY_THRESHOLD = 1e-3
SINDY_TUNED = f"DiscreteSINDy, threshold {SINDY_THRESHOLD:g}"
#: One untimed run of every method on each map before the timed ones.
WARMUP = True
COMMAND = "python -m benchmarks.peers"


@dataclass(frozen=True)
class MapSpec:
    """One stream: a registered plant with its defaults, and the coordinates of the efuzzy
    learners that take ``coordinates`` on it (ss-fbem, ets)."""

    plant: str
    label: str
    coordinates: str = "raw"


MAPS = (
    MapSpec("henon", "Henon"),
    MapSpec("lozi", "Lozi"),
    MapSpec("henon-3d", "Hénon 3-D"),
    # raw granules are at most rho < 1 wide; the attractor is ~40 units wide, so in raw
    # coordinates ss-fbem makes a rule of nearly every sample (ets clusters alike)
    MapSpec("lorenz", "Lorenz", coordinates="minmax"),
    MapSpec("ikeda", "Ikeda"),
)


@dataclass(frozen=True)
class Stream:
    """The uncontrolled orbit ``x(0) .. x(k_f + 1)`` of a map (``u = 0``)."""

    spec: MapSpec
    plant: efuzzy.Plant
    states: np.ndarray

    @classmethod
    def of(cls, spec: MapSpec, k_f: int = K_F) -> Stream:
        plant = efuzzy.make("plant", spec.plant)
        u, x = np.zeros(plant.n_inputs), plant.x0
        states = [x]
        for k in range(k_f + 1):
            x = np.asarray(plant.step(k, x, u), dtype=float)
            states.append(x)
        return cls(spec, plant, np.array(states))

    @property
    def bounds(self) -> np.ndarray:
        """(n, 2) range ``[min, max]`` of each state over the stream."""
        return np.column_stack([self.states.min(axis=0), self.states.max(axis=0)])


class Peer(Protocol):
    """What the protocol needs of a method (efuzzy's learners and every peer adapter)."""

    def learn_one(self, x: np.ndarray, x_next: np.ndarray) -> None: ...

    def predict_one(self, x: np.ndarray) -> np.ndarray | None: ...

    def rules(self) -> str: ...


def one_step(peer: Peer, states: np.ndarray, k_f: int = K_F) -> tuple[float, list[float]]:
    """Eq. (rmsee) of the a-priori estimates for ``k = 1 .. k_f``, and each step's error.

    The order of ``efuzzy.prediction.predict_stream``: learn at ``k = 0``; then predict and
    learn. An estimate of None (no model yet) is not scored (its error is NaN), as there.
    """
    total, errors = 0.0, []
    peer.learn_one(states[0], states[1])
    for k in range(1, k_f + 1):
        estimate = peer.predict_one(states[k])
        error = float("nan") if estimate is None else float(
            np.linalg.norm(states[k + 1] - estimate))
        if estimate is not None:
            total += error
        errors.append(error)
        peer.learn_one(states[k], states[k + 1])
    scored = k_f - int(np.isnan(errors).sum())
    return (total / scored if scored else float("nan")), errors


def md_cell(text: str) -> str:
    """``text`` safe inside a Markdown table cell."""
    return text.replace("|", "\\|")


class Unavailable(Exception):
    """A method cannot run here; the message says why."""


# ---- efuzzy's learners --------------------------------------------------------------------


class EfuzzyPeer:
    """An efuzzy learner on the uncontrolled stream (``u = 0``)."""

    def __init__(self, learner: efuzzy.Learner, n_inputs: int) -> None:
        self.learner, self._u = learner, np.zeros(n_inputs)

    def learn_one(self, x: np.ndarray, x_next: np.ndarray) -> None:
        self.learner.learn_one(x, self._u, x_next)

    def predict_one(self, x: np.ndarray) -> np.ndarray | None:
        return self.learner.predict_one(x, self._u)

    def rules(self) -> str:
        return str(self.learner.n_rules)


def _takes(learner: str, parameter: str) -> bool:
    return parameter in inspect.signature(efuzzy.get("learner", learner)).parameters


def takes_plant(name: str) -> bool:
    """Whether the learner of efuzzy row ``name`` takes the plant (an oracle)."""
    return _takes(learner_of(name), "plant")


def _sindy_params(stream: Stream) -> dict[str, Any]:
    return {"threshold": SINDY_THRESHOLD} if stream.spec.plant == "lorenz" else {}


#: efuzzy learners' settings beyond their registry defaults: name -> (parameters on a
#: stream, description). Besides these, a learner that takes ``coordinates`` works in
#: min-max coordinates on a map whose :attr:`MapSpec.coordinates` says so (Lorenz).
EFUZZY_TUNING: dict[str, tuple[Callable[[Stream], dict[str, Any]], str]] = {
    "ss-fbem": (lambda stream: {"rho": RHO}, f"rho = {RHO:g} (the paper's finest Table 1 "
                "setting); other options default"),
    "sindy": (_sindy_params, "registry defaults (degree 2, STLSQ threshold 0.05, window 100, "
              f"period 25); Lorenz: threshold {SINDY_THRESHOLD:g} (its terms scale with dt = "
              "0.01 and fall under 0.05)"),
}

#: Extra efuzzy rows: row name -> (registry name, parameters, description).
EFUZZY_VARIANTS: dict[str, tuple[str, dict[str, Any], str]] = {
    "rls-affine, forgetting 0.9": ("rls-affine", {"forgetting": 0.9}, (
        "forgetting 0.9 instead of the default 0.98: the setting with which it settles in "
        "the closed-loop table (studies/peers.toml)")),
}


def learner_of(name: str) -> str:
    """Registry name of efuzzy row ``name`` (a learner, or a variant of one)."""
    return EFUZZY_VARIANTS[name][0] if name in EFUZZY_VARIANTS else name


def efuzzy_params(name: str, stream: Stream) -> dict[str, Any]:
    """Parameters of efuzzy row ``name`` on ``stream``: :data:`EFUZZY_VARIANTS` or
    :data:`EFUZZY_TUNING` (else the registry defaults), min-max coordinates where the map asks
    for them, and the plant for an oracle."""
    learner = learner_of(name)
    if name in EFUZZY_VARIANTS:
        params = dict(EFUZZY_VARIANTS[name][1])
    else:
        params = EFUZZY_TUNING[name][0](stream) if name in EFUZZY_TUNING else {}
    if stream.spec.coordinates == "minmax" and _takes(learner, "coordinates"):
        params.update(coordinates="minmax", bounds=stream.bounds)
    if _takes(learner, "plant"):
        params["plant"] = stream.plant.clone()
    return params


def efuzzy_settings(name: str) -> str:
    """The settings column of efuzzy row ``name``."""
    learner = learner_of(name)
    if name in EFUZZY_VARIANTS:
        text = EFUZZY_VARIANTS[name][2]
    else:
        text = EFUZZY_TUNING[name][1] if name in EFUZZY_TUNING else "registry defaults"
    if _takes(learner, "coordinates"):
        text += "; raw coordinates (Lorenz: min-max on the stream's range)"
    if _takes(learner, "plant"):
        text += ("; ORACLE: given the plant, it returns the plant's exact linearisation (a "
                 "limit row, not a competitor)")
    return text


def efuzzy_peer(name: str, stream: Stream) -> EfuzzyPeer:
    learner = efuzzy.make("learner", learner_of(name), **efuzzy_params(name, stream))
    return EfuzzyPeer(learner, stream.plant.n_inputs)


def check_protocol(name: str, stream: Stream, error: float, k_f: int) -> None:
    """The benchmark's loop gives exactly ``predict_stream``'s error for an efuzzy learner."""
    learner = efuzzy.make("learner", learner_of(name), **efuzzy_params(name, stream))
    reference = predict_stream(stream.plant.clone(), learner, k_f, history=False)
    expected = reference.metrics["rmse"]
    if not (expected == error or (np.isnan(expected) and np.isnan(error))):
        raise RuntimeError(f"{name} on {stream.spec.label}: the benchmark loop gives {error!r}, "
                           f"predict_stream {expected!r}")


# ---- River ---------------------------------------------------------------------------------


class RiverPeer:
    """One River regressor per state, on the features ``{"x1": x1(k), ..., "xn": xn(k)}``.

    ``build`` returns ``(model, rule_counter)``: the pipeline and a function of it giving its
    rule count (None for a method without rules).
    """

    def __init__(self, build: Callable[[], tuple[Any, Callable[[Any], int] | None]],
                 n: int) -> None:
        built = [build() for _ in range(n)]
        self.models = [model for model, _ in built]
        self._count = built[0][1]
        self._names = [f"x{j + 1}" for j in range(n)]

    def _features(self, x: np.ndarray) -> dict[str, float]:
        return dict(zip(self._names, x.tolist(), strict=True))

    def learn_one(self, x: np.ndarray, x_next: np.ndarray) -> None:
        features = self._features(x)
        for model, target in zip(self.models, x_next.tolist(), strict=True):
            model.learn_one(features, target)

    def predict_one(self, x: np.ndarray) -> np.ndarray:
        features = self._features(x)
        return np.array([model.predict_one(features) for model in self.models], dtype=float)

    def rules(self) -> str:
        return "" if self._count is None else "+".join(str(self._count(m)) for m in self.models)


def _amrules():
    from river import drift, preprocessing, rules

    model = preprocessing.StandardScaler() | rules.AMRules(
        delta=0.01, n_min=50, drift_detector=drift.ADWIN())
    return model, lambda m: len(m["AMRules"])


def _hoeffding_tree():
    from river import preprocessing, tree

    model = preprocessing.StandardScaler() | tree.HoeffdingAdaptiveTreeRegressor(
        grace_period=50, model_selector_decay=0.3, seed=0)
    return model, lambda m: m["HoeffdingAdaptiveTreeRegressor"].n_leaves


def _knn():
    from river import neighbors

    return neighbors.KNNRegressor(engine=neighbors.SWINN(seed=0)), None


def _polynomial_regression():
    from river import feature_extraction, linear_model, preprocessing

    model = (feature_extraction.PolynomialExtender(degree=2) | preprocessing.StandardScaler()
             | linear_model.LinearRegression())
    return model, None


#: River method -> (builder of one per-state model, settings and why).
RIVER_PEERS: dict[str, tuple[Callable[[], tuple[Any, Any]], str]] = {
    "AMRules": (_amrules, "StandardScaler | AMRules(delta=0.01, n_min=50, "
                "drift_detector=ADWIN()), River's example; rules = len(model), the default "
                "rule not counted"),
    "HoeffdingAdaptiveTreeRegressor": (
        _hoeffding_tree, "StandardScaler | HoeffdingAdaptiveTreeRegressor(grace_period=50, "
        "model_selector_decay=0.3, seed=0), River's example; rules = leaves"),
    "KNNRegressor": (_knn, "KNNRegressor() with River's defaults (n_neighbors=5, SWINN "
                     "engine, exact search for the first 500 samples), as in River's "
                     "example; SWINN(seed=0) for repeatability"),
    "PolynomialExtender | LinearRegression": (
        _polynomial_regression, "PolynomialExtender(degree=2) | StandardScaler | "
        "LinearRegression() (SGD, lr 0.01), the pipeline of River's PolynomialExtender "
        "example; the degree-2 features hold the Henon maps exactly"),
}


def river_peer(name: str, stream: Stream) -> RiverPeer:
    try:
        import river  # noqa: F401
    except ImportError as exc:
        raise Unavailable(f"river is not installed ({exc}); pip install 'efuzzy[peers]'") from exc
    return RiverPeer(RIVER_PEERS[name][0], stream.states.shape[1])


# ---- pysindy -------------------------------------------------------------------------------


class SindyPeer:
    """pysindy's discrete-time SINDy, ``x(k+1) = Theta(x(k)) Xi``, refit from scratch on the
    data so far (or the last ``window`` samples) after every sample until ``period`` samples
    have arrived, then every ``period`` samples. The optimiser is pysindy's default STLSQ
    (threshold 0.1, ridge alpha 0.05, unbiased refit on the kept terms), with ``threshold``
    instead of 0.1 when given."""

    def __init__(self, degree: int = 2, period: int = SINDY_PERIOD, window: int | None = None,
                 threshold: float | None = None) -> None:
        self.degree, self.period, self.window = degree, period, window
        self.threshold = threshold
        self._x: list[np.ndarray] = []
        self._next: list[np.ndarray] = []
        self.model = None

    def learn_one(self, x: np.ndarray, x_next: np.ndarray) -> None:
        self._x.append(x)
        self._next.append(x_next)
        seen = len(self._x)
        if seen < self.period or seen % self.period == 0:
            self._refit()

    def _refit(self) -> None:
        import pysindy as ps

        start = 0 if self.window is None else max(0, len(self._x) - self.window)
        optimizer = ps.STLSQ() if self.threshold is None else ps.STLSQ(threshold=self.threshold)
        model = ps.DiscreteSINDy(optimizer=optimizer,
                                 feature_library=ps.PolynomialLibrary(degree=self.degree))
        with warnings.catch_warnings():  # STLSQ warns while too few samples support a term
            warnings.simplefilter("ignore", UserWarning)
            model.fit(np.array(self._x[start:]), t=1, x_next=np.array(self._next[start:]))
        self.model = model

    def predict_one(self, x: np.ndarray) -> np.ndarray | None:
        return None if self.model is None else np.asarray(self.model.predict(x[None, :]))[0]

    def rules(self) -> str:
        return ""

    def coefficients(self) -> dict[str, list[float]]:
        """Identified coefficient of each library term, one list entry per state."""
        names = self.model.get_feature_names()
        return dict(zip(names, self.model.coefficients().T.tolist(), strict=True))


def sindy_peer(stream: Stream, threshold: float | None = None) -> SindyPeer:
    try:
        import pysindy  # noqa: F401
    except ImportError as exc:
        raise Unavailable(f"pysindy is not installed ({exc}); pip install 'efuzzy[peers]'"
                          ) from exc
    return SindyPeer(threshold=threshold)


def true_polynomial(stream: Stream) -> dict[str, list[float]] | None:
    """Exact coefficients of the polynomial maps in pysindy's degree-2 library (None else)."""
    p = stream.plant
    if stream.spec.plant == "henon":
        return {"1": [1.0, 0.0], "x1": [1.0, 0.0], "x0^2": [-p.alpha, 0.0], "x0": [0.0, p.beta]}
    if stream.spec.plant == "henon-3d":
        return {"1": [p.a, 0.0, 0.0], "x1^2": [-1.0, 0.0, 0.0], "x2": [-p.b, 0.0, 0.0],
                "x0": [0.0, 1.0, 0.0], "x1": [0.0, 0.0, 1.0]}
    return None


def polynomial_text(coefficients: dict[str, list[float]], n: int) -> str:
    """``x1(k+1) = ...; x2(k+1) = ...`` from pysindy's terms (its ``x0`` is the state x1)."""
    def term(name: str) -> str:
        return re.sub(r"x(\d+)", lambda m: f"x{int(m.group(1)) + 1}", name)

    equations = []
    for j in range(n):
        parts = [f"{c[j]:.6g}" + ("" if t == "1" else f" {term(t)}")
                 for t, c in coefficients.items() if c[j]]
        equations.append(f"x{j + 1}(k+1) = " + (" + ".join(parts) or "0").replace("+ -", "- "))
    return "; ".join(equations)


# ---- methods, measurement ------------------------------------------------------------------


@dataclass(frozen=True)
class Method:
    family: str
    name: str
    settings: str
    build: Callable[[Stream], Peer] | None = None  # None: runs in the efs subprocess
    unavailable: str = ""
    note: str = ""  # shown after the name in the tables

    @property
    def label(self) -> str:
        """Table label: the name as code, a pipeline's ``|`` escaped outside the code spans."""
        name = " \\| ".join(f"`{p.strip()}`" for p in self.name.split("|"))
        return f"{self.family} {name}" + (f" {self.note}" if self.note else "")


#: The note on an oracle's rows.
ORACLE_NOTE = "(ORACLE: sees the plant; a limit, not a competitor)"


def _efuzzy_method(name: str) -> Method:
    note = ORACLE_NOTE if takes_plant(name) else ""
    return Method("efuzzy", name, efuzzy_settings(name), lambda s: efuzzy_peer(name, s),
                  note=note)


def methods(with_efs: bool) -> list[Method]:
    """Every method of the table, in order: efuzzy's learners (ss-fbem first, each learner
    followed by its variants, oracles last), River, pysindy, efs."""
    out, oracles = [], []
    for info in sorted(efuzzy.list_plugins("learner"), key=lambda i: i.name != "ss-fbem"):
        if not info.loaded:
            out.append(Method("efuzzy", info.name, "", unavailable=(
                f"registered ({info.target}, {info.origin}) but does not load: {info.error}")))
            continue
        rows = [_efuzzy_method(info.name)] + [
            _efuzzy_method(v) for v, (learner, _, _) in EFUZZY_VARIANTS.items()
            if learner == info.name]
        (oracles if takes_plant(info.name) else out).extend(rows)
    out += oracles
    for name, (_, settings) in RIVER_PEERS.items():
        out.append(Method("River", name, settings, lambda s, name=name: river_peer(name, s)))
    schedule = (f"refit on all data so far after each of the first {SINDY_PERIOD} samples, "
                f"then every {SINDY_PERIOD}")
    out.append(Method("pysindy", "DiscreteSINDy", (
        f"PolynomialLibrary(degree=2), pysindy's default STLSQ (threshold 0.1, alpha 0.05); "
        f"{schedule}"), sindy_peer))
    out.append(Method("pysindy", SINDY_TUNED, (
        f"as above with STLSQ(threshold={SINDY_THRESHOLD:g}): below every coefficient of the "
        "five maps (the smallest, Lorenz's, scale with dt = 0.01), which the default 0.1 "
        "prunes"), lambda s: sindy_peer(s, SINDY_THRESHOLD)))
    if with_efs:
        for name in EFS_METHODS:
            out.append(Method("evolvingfuzzysystems", name, (
                "library defaults; states min-max scaled to [0, 1] with the stream's range, "
                "as its documentation asks; one model per state"), None))
    return out


@dataclass
class Cell:
    """One method on one map: medians over repetitions."""

    error: float = float("nan")
    scored: int = 0
    rules: str = ""
    us: float = float("nan")
    failed: str = ""
    spread: float = 0.0  # max - min error over repetitions (0 for a deterministic method)
    steps: list[float] = field(default_factory=list)  # per-step errors of the first run
    coefficients: dict[str, list[float]] | None = None  # SINDy's identified model
    peer: Peer | None = None  # the model of the first timed run, after the stream


def summarise(errors: list[float], seconds: list[float], k_f: int) -> tuple[float, float, float]:
    """Median error, its spread over repetitions, median microseconds per sample."""
    return (statistics.median(errors), max(errors) - min(errors),
            statistics.median(seconds) / (k_f + 1) * 1e6)


@dataclass(frozen=True)
class Outcome:
    """One run of a method on a stream: its error, per-step errors and the model after it."""

    error: float
    steps: list[float]
    peer: Peer


def attempt(method: Method, stream: Stream, k_f: int) -> Outcome | str:
    """One run: a fresh model of ``method`` on the whole stream, or why it could not run."""
    try:
        peer = method.build(stream)
        error, steps = one_step(peer, stream.states, k_f)
    except Unavailable as exc:
        return str(exc)
    except Exception as exc:  # noqa: BLE001 - a method that fails on a stream is reported
        return f"failed: {type(exc).__name__}: {exc}"
    return Outcome(error, steps, peer)


def measure(chosen: list[Method], stream: Stream, k_f: int, repeats: int,
            warmup: bool = WARMUP) -> dict[str, Cell]:
    """The cells of the in-process methods on ``stream``, timed by
    :func:`benchmarks.harness.interleaved` (``repeats`` runs each, order rotated)."""
    runs = {m.name: [functools.partial(attempt, m, stream, k_f)] * repeats
            for m in chosen if m.build is not None and not m.unavailable}
    cells = {}
    for name, timing in interleaved(runs, warmup=warmup).items():
        failed = [r for r in timing.results if isinstance(r, str)]
        if failed:
            cells[name] = Cell(failed=failed[0])
            continue
        first = timing.results[0]
        if isinstance(first.peer, EfuzzyPeer):
            check_protocol(name, stream, first.error, k_f)
        error, spread, us = summarise([r.error for r in timing.results], timing.times, k_f)
        coefficients = first.peer.coefficients() if isinstance(first.peer, SindyPeer) else None
        cells[name] = Cell(error, k_f - int(np.isnan(first.steps).sum()), first.peer.rules(),
                           us, spread=spread, steps=first.steps, coefficients=coefficients,
                           peer=first.peer)
    return cells


# ---- evolvingfuzzysystems in its own environment -----------------------------------------


def efs_python(cache: Path) -> Path:
    """Interpreter of the numpy < 2 environment with evolvingfuzzysystems (built on first use).

    Raises :class:`Unavailable` with the failing command's output when it cannot be built.
    """
    venv = cache / "efs-numpy1"
    python = venv / ("Scripts/python.exe" if os.name == "nt" else "bin/python")
    ready = venv / "efuzzy-peers-ready"
    if ready.exists() and ready.read_text() == "\n".join(EFS_REQUIREMENTS):
        return python
    steps = ([sys.executable, "-m", "venv", "--clear", str(venv)],
             [str(python), "-m", "pip", "install", "--quiet", "--disable-pip-version-check",
              *EFS_REQUIREMENTS],
             [str(python), "-c", "import evolvingfuzzysystems.eFS"])
    for command in steps:
        try:
            out = subprocess.run(command, capture_output=True, text=True, timeout=1800)
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise Unavailable(f"`{' '.join(command[:4])} ...` could not run: {exc}") from exc
        if out.returncode:
            tail = " ".join((out.stderr or out.stdout).strip().splitlines()[-3:])
            raise Unavailable(f"`{' '.join(command[:5])} ...` exited with {out.returncode}: "
                              f"{tail}")
    ready.write_text("\n".join(EFS_REQUIREMENTS))
    return python


def run_efs(streams: list[Stream], k_f: int, repeats: int, cache: Path, warmup: bool = WARMUP
            ) -> tuple[dict[tuple[str, str], Cell], dict[str, str]]:
    """evolvingfuzzysystems' cells by ``(method, map label)`` and the versions it ran with."""
    python = efs_python(cache)
    job = {"k_f": k_f, "repeats": repeats, "warmup": warmup, "streams": {
        s.spec.label: {"states": s.states.tolist(), "bounds": s.bounds.T.tolist()}
        for s in streams}}
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    env.pop("PYTHONPATH", None)
    with tempfile.TemporaryDirectory() as tmp:
        out_path = Path(tmp) / "efs.json"
        out = subprocess.run([str(python), str(EFS_WORKER), str(out_path)], input=json.dumps(job),
                             capture_output=True, text=True, env=env, timeout=6 * 3600)
        if out.returncode:
            tail = " ".join(out.stderr.strip().splitlines()[-3:])
            raise Unavailable(f"the evolvingfuzzysystems worker exited with {out.returncode}: "
                              f"{tail}")
        report = json.loads(out_path.read_text())
    cells = {}
    for r in report["results"]:
        if "failed" in r:
            cells[(r["method"], r["map"])] = Cell(failed=f"failed: {r['failed']}")
            continue
        error, spread, us = summarise(r["errors"], r["seconds"], k_f)
        cells[(r["method"], r["map"])] = Cell(error, k_f, "+".join(map(str, r["rules"])), us,
                                              spread=spread, steps=r["steps"])
    return cells, report["versions"]


# ---- report --------------------------------------------------------------------------------


def rho_sensitivity(streams: list[Stream], k_f: int) -> list[str]:
    """ss-fbem's rules and error across rho on every map (the settings the table uses, else
    default), through ``predict_stream``."""
    lines = ["| rho | " + " | ".join(s.spec.label for s in streams) + " |",
             "|---|" + "---|" * len(streams)]
    for rho in RHOS:
        cells = []
        for s in streams:
            params = dict(efuzzy_params("ss-fbem", s), rho=rho)
            m = predict_stream(s.plant.clone(), efuzzy.make("learner", "ss-fbem", **params), k_f,
                               history=False).metrics
            cells.append(f"{m['rmse']:.4f} ({m['rules']})")
        lines.append(f"| {rho:g} | " + " | ".join(cells) + " |")
    return lines


def fmt_error(c: Cell, k_f: int) -> str:
    if c.failed:
        return "n/a"
    text = f"{c.error:.3g}" + (f" ({c.scored}/{k_f} scored)" if c.scored != k_f else "")
    return text + (f" ±{c.spread / 2:.2g}" if c.spread else "")


@dataclass
class Report:
    streams: list[Stream]
    methods: list[Method]
    cells: dict[tuple[str, str], Cell]
    k_f: int
    repeats: int
    efs_note: str = ""
    versions: dict[str, str] = field(default_factory=dict)
    wall: float = 0.0
    load: tuple[float, float] = (float("nan"), float("nan"))
    rho_lines: list[str] = field(default_factory=list)
    machine: dict[str, Any] = field(default_factory=dict)  # harness.machine_state() before

    def shown(self) -> list[Method]:
        """The methods that ran (those that could not are listed with the reason)."""
        return [m for m in self.methods if not m.unavailable
                and not (m.family == "evolvingfuzzysystems" and self.efs_note)]

    def table(self, title: str, value: Callable[[Cell, str], str]) -> list[str]:
        """A table with one row per method shown and one column per map; ``value(cell, map
        label)`` gives a cell's text."""
        labels = [s.spec.label for s in self.streams]
        lines = [f"### {title}", "", "| method | " + " | ".join(labels) + " |",
                 "|---|" + "---|" * len(labels)]
        for m in self.shown():
            row = [value(self.cells[(m.name, label)], label) for label in labels]
            lines.append(f"| {m.label} | " + " | ".join(row) + " |")
        return lines + [""]

    def ratio(self, cell: Cell, label: str) -> str:
        """``cell``'s median time over ss-fbem's on the same map."""
        base = self.cells.get(("ss-fbem", label))
        if cell.failed or base is None or base.failed:
            return "n/a"
        r = cell.us / base.us
        return f"{r:,.0f}" if r >= 100 else f"{r:.2g}"

    def sindy_lines(self) -> list[str]:
        """Per SINDy row and map: the error once SINDy refits on its schedule, and on the
        polynomial maps the largest coefficient error of its last model against the map."""
        lines = []
        for name in ("DiscreteSINDy", SINDY_TUNED):
            for s in self.streams:
                cell = self.cells.get((name, s.spec.label))
                if cell is None or cell.failed:
                    continue
                line = (f"- `{name}`, {s.spec.label}: mean error over k = {SINDY_PERIOD + 1} "
                        f".. {self.k_f} {np.nanmean(cell.steps[SINDY_PERIOD:]):.2g}")
                truth = true_polynomial(s)
                if truth is not None and cell.coefficients is not None:
                    found, n = cell.coefficients, s.states.shape[1]
                    worst = max(abs(found.get(t, [0.0] * n)[j] - truth.get(t, [0.0] * n)[j])
                                for t in set(found) | set(truth) for j in range(n))
                    line += (f"; largest coefficient error {worst:.1e}; last model "
                             f"{polynomial_text(found, n)}")
                lines.append(line)
        return lines

    def load_line(self) -> str:
        cores = os.cpu_count()
        return (f"Machine load (1-minute load average) {self.load[0]:.1f} at the start and "
                f"{self.load[1]:.1f} at the end of the run, on {cores} logical cores; the "
                "times are inflated by that load, so compare the ratios, not the absolute "
                "times.")

    def markdown(self) -> str:
        k_f = self.k_f
        machine = self.machine or {"load": (float("nan"),) * 3}
        out = [header("One-step prediction: efuzzy's learners and their peers", COMMAND,
                      self.wall, machine),
               "See the docstring of `benchmarks/peers.py` for the protocol.", "",
               "<!-- --8<-- [start:tables] -->",
               f"Table 1 protocol, k_f = {k_f}, a-priori estimates, eq. (rmsee); medians over "
               f"{self.repeats} repetitions (± half the spread where repetitions differ); "
               "µs per sample = one learn + one predict, wall clock, BLAS on one thread, "
               "timed by `benchmarks.harness.interleaved` (methods interleaved, one warm-up "
               "run each). " + self.load_line(), ""]
        out += self.table("Error, eq. (rmsee)", lambda c, _: fmt_error(c, k_f))
        half = k_f // 2
        out += self.table(f"Error over the second half, k = {half + 1} .. {k_f} (after the "
                          "early transient; first repetition)",
                          lambda c, _: "n/a" if c.failed else f"{np.nanmean(c.steps[half:]):.3g}")
        out += self.table("Rules after the last sample (per-state models: one count per state)",
                          lambda c, _: "n/a" if c.failed else (c.rules or "-"))
        out += self.table("Microseconds per sample (median)", lambda c, _: "n/a" if c.failed
                          else f"{c.us:,.0f}" if c.us >= 100 else f"{c.us:.1f}")
        out += self.table("Time per sample relative to ss-fbem on the same map (ratio of "
                          "medians; evolvingfuzzysystems runs after the others, in its own "
                          "process)", self.ratio)
        out += ["### SINDy after its warm-up, and its last model", ""] + self.sindy_lines() + [""]
        out += ["### ss-fbem across rho: error (rules)", ""] + self.rho_lines + [""]
        out += ["### Settings", "", "| method | settings |", "|---|---|"]
        out += [f"| {m.label} | {md_cell(m.settings)} |" for m in self.shown()]
        out += [""]
        skipped = [f"- {m.label}: {m.unavailable}" for m in self.methods if m.unavailable]
        if self.efs_note:
            skipped.append(f"- evolvingfuzzysystems: not runnable here: {self.efs_note}")
        for (name, label), c in self.cells.items():
            if c.failed:
                skipped.append(f"- `{name}` on {label}: {c.failed}")
        out += ["### Not run or failed", ""] + (skipped or ["- none"]) + [""]
        out += ["<!-- --8<-- [end:tables] -->", "", "### Environment", "",
                "- " + ", ".join(f"{k} {v}" for k, v in self.versions.items()),
                f"- wall time of the run: {self.wall:.0f} s; load average (1 min) "
                f"{self.load[0]:.2f} at the start, {self.load[1]:.2f} at the end", ""]
        return "\n".join(out)


def versions() -> dict[str, str]:
    found = {"python": platform.python_version(), "machine": platform.machine()}
    for name in ("efuzzy", "numpy", "river", "pysindy", "scikit-learn"):
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = "not installed"
    return found


def load_average() -> float:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


def run(maps: list[MapSpec], k_f: int, repeats: int, with_efs: bool, cache: Path) -> Report:
    start, load, machine = time.perf_counter(), load_average(), machine_state()
    streams = [Stream.of(spec, k_f) for spec in maps]
    chosen = methods(with_efs)
    report = Report(streams, chosen, {}, k_f, repeats, versions=versions(), machine=machine)
    with one_thread():
        for stream in streams:
            for name, cell in measure(chosen, stream, k_f, repeats).items():
                report.cells[(name, stream.spec.label)] = cell
                print(f"{stream.spec.label:>10}  {name:<40} {fmt_error(cell, k_f)}",
                      file=sys.stderr, flush=True)
        report.rho_lines = rho_sensitivity(streams, k_f)
    if with_efs:
        try:
            cells, efs_versions = run_efs(streams, k_f, repeats, cache)
            report.cells.update(cells)
            report.versions.update({f"{k} (efs environment)": v for k, v in efs_versions.items()})
        except Unavailable as exc:
            report.efs_note = str(exc)
    report.wall, report.load = time.perf_counter() - start, (load, load_average())
    return report


def default_cache() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "efuzzy-benchmarks"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", nargs="+", choices=[m.plant for m in MAPS],
                        default=[m.plant for m in MAPS])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-efs", action="store_true",
                        help="skip the evolvingfuzzysystems section")
    parser.add_argument("--cache-dir", type=Path, default=default_cache(),
                        help="where the numpy < 2 environment for evolvingfuzzysystems lives")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    maps = [m for m in MAPS if m.plant in args.maps]
    report = run(maps, K_F, args.repeats, not args.no_efs, args.cache_dir)
    text = report.markdown()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text, encoding="utf-8")
    print(text)


if __name__ == "__main__":
    main()
