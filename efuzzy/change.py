"""Sequential change detection on one-step prediction residuals, one test per rule.

An evolving rule base learns a time-varying plant by recursive least squares, which follows a
slow drift but, once a rule's covariance has shrunk, not an abrupt change: the model stays
wrong where the plant changed. A :class:`ChangeDetector` watches the evidence a learner already
has -- the a-priori residual ``e = x(k+1) - x~^i(k+1)`` of every rule it trains on a sample --
and tells which rules' residuals have jumped, so the learner can re-open exactly those models.

The residual of rule ``i`` is normalised by the rule's own reference level,

    z^i = ||e|| / sqrt(mean of ||e||^2 over the rule's past samples),

which makes every test scale-free: the same thresholds serve a granule whose model errs by
1e-3 and one that errs by 0.1, and no threshold is in the plant's units. A rule is tested only
after ``warmup`` samples (its reference level must exist), and a sample that the test counts
as evidence of a change (``z > allowance`` for the CUSUM) does not enter the reference level,
so a change cannot raise the bar it is measured against.

Detectors:

``"cusum"`` (:class:`ResidualCUSUM`, default, no dependency)
    One-sided CUSUM of the normalised residuals, ``g = max(0, g + z - allowance)``, alarm at
    ``g > threshold``.
``"page-hinkley"``, ``"adwin"``, ``"kswin"`` (:class:`RiverDetector`, needs ``river``)
    River's detectors (``river.drift``, default parameters), one per rule, fed the same
    normalised residual ``z``; only increases count (a residual that *falls* is a model that
    learns).

State. The per-rule statistics are three plain arrays indexed by rule that the learner owns,
grows and saves with its rule storage (a new rule starts at zero in each): ``count`` (int64,
the samples in each rule's reference level), ``sumsq`` (float64, the sum of their
``||e||^2``) and ``statistic`` (float64, the test statistic: the CUSUM ``g``; River: the last
``z``). So the state is O(rules), never O(samples). A detector holds only its settings --
except River's, whose per-rule state is a River object (:class:`RiverDetector`).

The learner-facing protocol is two-phase so a learner can stay atomic (compute everything,
then store): :meth:`ChangeDetector.test` computes the outcome without touching anything,
:meth:`ChangeDetector.commit` stores it (and restarts the rules the learner re-opened).
"""

from __future__ import annotations

import copy
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from ._validation import check_choice, check_int, check_range
from .errors import ConfigError

__all__ = [
    "CHANGE_DETECTORS",
    "ChangeDetector",
    "ChangeEvent",
    "Outcome",
    "ResidualCUSUM",
    "RiverDetector",
    "make_detector",
]

#: Names accepted by :func:`make_detector` (and by the learners' ``change_detection``).
CHANGE_DETECTORS = ("off", "cusum", "page-hinkley", "adwin", "kswin")


@dataclass(frozen=True)
class ChangeEvent:
    """One detection: the learner's sample index, the rule, the test statistic at the alarm.

    ``sample`` counts the learner's ``learn_one`` calls from 0 (a loop's log puts the event
    in the row of the step that learnt the sample); ``statistic`` is the detector's own (the
    CUSUM value ``g`` for ``"cusum"``, the normalised residual ``z`` of the alarm sample for
    River's).
    """

    sample: int
    rule: int
    statistic: float


class Outcome(NamedTuple):
    """What :meth:`ChangeDetector.test` found for the rules it was given (not yet stored).

    Plain lists, one entry per tested rule: a learner tests one to a few rules per sample,
    where scalar arithmetic beats array calls.
    """

    rules: list[int]  # rules tested
    sq: list[float]  # squared residual norms
    z: list[float]  # normalised residuals (NaN while a rule warms up)
    statistic: list[float]  # each rule's test statistic after this sample
    fired: list[bool]  # its test fired
    objects: tuple[Any, ...] = ()  # detector objects of the tested rules (River), else ()

    @property
    def any(self) -> bool:
        """Whether some rule's test fired."""
        return any(self.fired)

    def events(self, sample: int) -> tuple[ChangeEvent, ...]:
        """One :class:`ChangeEvent` per fired rule, at learner sample ``sample``."""
        return tuple(ChangeEvent(sample, rule, g) for rule, g, hit
                     in zip(self.rules, self.statistic, self.fired, strict=True) if hit)


class ChangeDetector(ABC):
    """Per-rule sequential test on residual vectors, on the learner's per-rule arrays.

    Parameters
    ----------
    warmup : int >= 2
        Samples a rule must have seen before it is tested (its reference level).
    """

    def __init__(self, warmup: int = 30) -> None:
        self.warmup = check_int("warmup", warmup, 2)

    def test(self, rules: np.ndarray, residuals: np.ndarray, count: np.ndarray,
             sumsq: np.ndarray, statistic: np.ndarray) -> Outcome:
        """Test one residual vector per rule (``rules`` (r,) distinct, ``residuals`` (r, n))
        against the per-rule arrays (module docstring); nothing is stored."""
        sq = [sum(v * v for v in row) for row in residuals.tolist()]
        z = []
        for s, n, total in zip(sq, count.take(rules).tolist(), sumsq.take(rules).tolist(),
                               strict=True):
            if n < self.warmup:  # no reference level yet
                z.append(math.nan)
                continue
            ref = total / n
            z.append(math.sqrt(s / ref) if ref > 0.0 else (0.0 if s == 0.0 else math.inf))
        rules_l = rules.tolist()
        new, fired, objects = self._update(rules_l, statistic.take(rules).tolist(), z)
        return Outcome(rules_l, sq, z, new, fired, objects)

    def commit(self, outcome: Outcome, count: np.ndarray, sumsq: np.ndarray,
               statistic: np.ndarray, restart: bool = False) -> None:
        """Store ``outcome`` in the per-rule arrays (in place); with ``restart`` every tested
        rule then starts afresh (no reference level, fresh test state)."""
        if restart:
            count[outcome.rules] = 0
            sumsq[outcome.rules] = 0.0
            statistic[outcome.rules] = 0.0
            return
        for rule, s, zr, g in zip(outcome.rules, outcome.sq, outcome.z, outcome.statistic,
                                  strict=True):
            if self._joins_reference(zr):
                count[rule] += 1
                sumsq[rule] += s
            statistic[rule] = g

    def _joins_reference(self, z: float) -> bool:
        """Whether a sample with normalised residual ``z`` (NaN: warming up) joins the
        reference level (default: every sample)."""
        return True

    @abstractmethod
    def _update(self, rules: list[int], statistic: list[float],
                z: list[float]) -> tuple[list[float], list[bool], tuple[Any, ...]]:
        """``(new statistic, fired, objects)`` of the tested rules after the normalised
        residuals ``z`` (NaN: the rule warms up, keeps its statistic and cannot fire); must
        not modify anything."""


class ResidualCUSUM(ChangeDetector):
    """One-sided CUSUM on normalised residuals (module docstring).

    ``g^i <- max(0, g^i + z^i - allowance)``; alarm when ``g^i > threshold``. Without a
    change ``z`` has mean square 1, so ``allowance`` is the residual size, in multiples of the
    rule's own RMS, below which a sample is no evidence at all, and ``threshold`` the excess
    evidence an alarm needs: with the defaults one sample at ``z > 8`` or two in a row at
    ``z > 6`` (measured figures in ``docs/notes/change-detection.md``). A sample with
    ``z > allowance`` stays out of the reference level. Its whole state is the learner's
    per-rule arrays (``statistic`` holds ``g``).

    Parameters
    ----------
    allowance : float > 0
    threshold : float > 0
    warmup : int >= 2
    """

    def __init__(
        self, allowance: float = 4.0, threshold: float = 4.0, warmup: int = 30
    ) -> None:
        super().__init__(warmup)
        self.allowance = check_range("allowance", allowance, 0.0, low_open=True)
        self.threshold = check_range("threshold", threshold, 0.0, low_open=True)

    def _update(self, rules: list[int], statistic: list[float],
                z: list[float]) -> tuple[list[float], list[bool], tuple[Any, ...]]:
        new, fired = [], []
        for g, zr in zip(statistic, z, strict=True):
            if not math.isnan(zr):
                g = max(0.0, g + zr - self.allowance)
            new.append(g)
            fired.append(g > self.threshold and not math.isnan(zr))
        return new, fired, ()

    def _joins_reference(self, z: float) -> bool:
        return not z > self.allowance  # NaN (warming up) joins


class RiverDetector(ChangeDetector):
    """One River drift detector per rule, fed the normalised residual ``z`` (increases only).

    The River objects are this detector's own per-rule state (:attr:`detectors`, rule ->
    object, made at a rule's first test), beside the learner's per-rule arrays.

    Parameters
    ----------
    kind : {"page-hinkley", "adwin", "kswin"}
        ``river.drift.PageHinkley(mode="up")``, ``river.drift.ADWIN()`` or
        ``river.drift.KSWIN(seed=0)``, otherwise with River's defaults. ADWIN and KSWIN are
        two-sided; an alarm counts only when the recent residuals are larger than the older
        ones (ADWIN: its mean estimate rose across the alarm; KSWIN: the mean of its recent
        sub-window exceeds the mean of the rest of its window). The statistic of an event is
        the alarm sample's ``z``.
    warmup : int >= 2
    """

    KINDS = ("page-hinkley", "adwin", "kswin")

    def __init__(self, kind: str, warmup: int = 30) -> None:
        super().__init__(warmup)
        self.kind = check_choice("kind", kind, self.KINDS)
        try:
            import river.drift  # noqa: F401
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ConfigError(
                f"change detector {kind!r} needs the optional dependency river "
                "(pip install river); the default detector 'cusum' needs nothing"
            ) from exc
        self.detectors: dict[int, Any] = {}

    def _make(self) -> Any:
        from river import drift

        if self.kind == "page-hinkley":
            return drift.PageHinkley(mode="up")
        return drift.ADWIN() if self.kind == "adwin" else drift.KSWIN(seed=0)

    def _update(self, rules: list[int], statistic: list[float],
                z: list[float]) -> tuple[list[float], list[bool], tuple[Any, ...]]:
        new, fired, objects = [], [], []
        for rule, g, zr in zip(rules, statistic, z, strict=True):
            det, hit = self.detectors.get(rule), False
            if not math.isnan(zr):
                det = self._make() if det is None else copy.deepcopy(det)
                before = det.estimation if self.kind == "adwin" else (
                    list(det.window) if self.kind == "kswin" else None)
                det.update(min(zr, 1e6))
                hit, g = bool(det.drift_detected and self._rose(det, before, zr)), zr
            new.append(g)
            fired.append(hit)
            objects.append(det)
        return new, fired, tuple(objects)

    def _rose(self, det: Any, before: Any, z: float) -> bool:
        if self.kind == "page-hinkley":
            return True  # mode="up" alarms on increases only
        if self.kind == "adwin":
            return det.estimation > before
        window = (before + [z])[-det.window_size:]
        recent, older = window[-det.stat_size:], window[: -det.stat_size]
        return float(np.mean(recent)) > float(np.mean(older))

    def commit(self, outcome: Outcome, count: np.ndarray, sumsq: np.ndarray,
               statistic: np.ndarray, restart: bool = False) -> None:
        """:meth:`ChangeDetector.commit`, and the tested rules' River objects."""
        super().commit(outcome, count, sumsq, statistic, restart)
        for rule, det in zip(outcome.rules, outcome.objects, strict=True):
            if restart:
                self.detectors.pop(rule, None)
            elif det is not None:
                self.detectors[rule] = det


def make_detector(name: str) -> ChangeDetector | None:
    """The detector called ``name`` (one of :data:`CHANGE_DETECTORS`), None for ``"off"``."""
    name = check_choice("change_detection", name, CHANGE_DETECTORS)
    if name == "off":
        return None
    if name == "cusum":
        return ResidualCUSUM()
    return RiverDetector(name)
