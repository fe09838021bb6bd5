"""Change detection: false alarms, detection delays, recovery, cost and memory.

Every detector of ``efuzzy.change`` (the default ``cusum`` and River's ``page-hinkley``,
``adwin``, ``kswin``) on the same cases, through the public API only:

* false alarms: the stationary Henon map streamed open loop (``--steps``, default 10^5) for
  the learner configurations ``--configs`` (``rls_update:rho``), the Lozi map streamed open
  loop, and the Lozi and 3-D Henon rows of ``studies/plants.toml`` and the measurement-noise
  row (std 0.001) for seeds 0-5, four designers each;
* the abrupt changes of ``studies/faults.toml`` (actuator fault at k = 550, constant jump and
  effectiveness jump at k = 560), four designers: ``simulate(..., change_at=...)``'s
  ``detection_delay``, ``recovery_steps`` (from the change until the state re-enters and
  holds the 2 % band) and ``detections``;
* cost: microseconds per ``learn_one`` (ρ = 0.3, RLS on every active rule, after 3000
  samples of the attractor), every detector and ``"off"`` timed interleaved by the harness
  (BLAS on one thread);
* what each half contributes (``--variants``): no detection; detection with B known;
  detection with B adaptive (the default); detection with B learned from the start;
* memory (``--memory``): a 10^6-step open-loop stream whose alpha switches 1.4 <-> 1.3
  every 10^4 steps (the orbit stays bounded; switching the constant term 1 <-> 0.85 lets it
  escape): pickled learner size, rules and detections every 10^5 steps.

    python -m benchmarks.change_detection --detectors cusum   # the default detector
    python -m benchmarks.change_detection --detectors page-hinkley adwin kswin \\
        --steps 20000 --configs active:0.3                    # River's (slower)
    python -m benchmarks.change_detection --variants          # known / adaptive / learned B
    python -m benchmarks.change_detection --memory            # the 10^6-step stream
    python -m benchmarks.change_detection --quick             # 10^4 steps, cusum, a look only

Prints Markdown tables; ``--out FILE`` also writes them, under the harness's header.
"""

from __future__ import annotations

import argparse
import pickle
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

import efuzzy
from efuzzy.change import CHANGE_DETECTORS

from .cases import henon_orbit
from .harness import header, interleaved, machine_state, markdown_table, one_thread, us

DESIGNERS = ("fuzzy-lyapunov", "feng-relaxed", "common-p", "lqr")
#: Open-loop learner configurations of the false-alarm table, ``rls_update:rho``.
CONFIGS = ("winner:0.3", "active:0.1", "active:0.3", "active:0.5", "active:0.8")
FAULTS = {
    "actuator fault k = 550": ({"constant": [[550, 1.0], [550, 0.85]],
                                "input_gain": [[550, 1.0], [550, 0.6]]}, 550),
    "constant 1 -> 1.15 k = 560": ({"constant": [[560, 1.0], [560, 1.15]]}, 560),
    "effectiveness 1 -> 0.6 k = 560": ({"input_gain": [[560, 1.0], [560, 0.6]]}, 560),
}
VARIANTS = {
    "no detection, B known": {"change_detection": "off", "input_model": "known"},
    "detection, B known": {"input_model": "known"},
    "detection, B adaptive (default)": {},
    "detection, B learned from the start (prior e1)": {"input_model": "learned",
                                                        "input_matrix": [[1.0], [0.0]]},
}


def learner(detector: str, **params):
    return efuzzy.make("learner", "ss-fbem", **{"rho": 0.3, "rls_update": "active",
                                                "change_detection": detector, **params})


def lozi_orbit(steps: int) -> np.ndarray:
    """The ``lozi`` plant's orbit (a = 1.7, b = 0.5, x(0) = [1, 0]), u = 0."""
    plant, u = efuzzy.make("plant", "lozi"), np.zeros(1)
    x = np.empty((steps + 1, 2))
    x[0] = plant.x0
    for k in range(steps):
        x[k + 1] = plant.step(k, x[k], u)
    return x


def stationary(detector: str, x: np.ndarray, rls_update: str, rho: float) -> int:
    """Detections of a learner streamed the open-loop orbit ``x`` (u = 0)."""
    model, u = learner(detector, rls_update=rls_update, rho=rho), np.zeros(1)
    for k in range(len(x) - 1):
        model.learn_one(x[k], u, x[k + 1])
    return model.n_changes


def closed_loop_alarms(detector: str, seeds: int = 6) -> dict[str, tuple[int, int, int]]:
    """(detections, runs with a detection, runs) on the stationary closed-loop rows."""
    cases = {
        "lozi (4 designers)": [dict(plant="lozi", setpoint=[0.45454545, 0.22727273],
                                    designer=d) for d in DESIGNERS],
        "henon-3d (4)": [dict(plant="henon-3d", setpoint=[0.88614066] * 3, designer=d)
                         for d in DESIGNERS],
        f"noise 0.001, seeds 0-{seeds - 1} ({4 * seeds})": [
            dict(plant="henon", measurement_noise=0.001, seed=s, designer=d)
            for d in DESIGNERS for s in range(seeds)],
    }
    out = {}
    for name, runs in cases.items():
        counts = []
        for run in runs:
            run = dict(run)
            res = efuzzy.simulate(run.pop("plant"), learner(detector), run.pop("designer"),
                                  "clarabel-direct", steps=600, control=(500, 600), **run)
            counts.append(res.metrics["detections"])
        out[name] = (int(sum(counts)), int(np.count_nonzero(counts)), len(counts))
    return out


def fault(detector: str, case: str, designer: str, **params) -> tuple:
    """(detection delay, recovery steps, detections) of one fault case."""
    schedule, change_at = FAULTS[case]
    m = efuzzy.simulate(efuzzy.make("plant", "henon-tv", **schedule),
                        learner(detector, **params), designer, "clarabel-direct", steps=700,
                        control=(500, 700), change_at=change_at).metrics
    return m["detection_delay"], m["recovery_steps"], m["detections"]


def costs(detectors: list[str], samples: int = 2000, instances: int = 5) -> dict[str, float]:
    """Microseconds per learn_one, median over ``instances`` warmed learners per detector,
    timed interleaved."""
    x, u = henon_orbit(3000 + instances * samples), np.zeros(1)

    def method(detector: str, i: int) -> Callable[[], None]:
        model = learner(detector)
        for k in range(3000):
            model.learn_one(x[k], u, x[k + 1])
        chunk = range(3000 + i * samples, 3000 + (i + 1) * samples)

        def run() -> None:
            for k in chunk:
                model.learn_one(x[k], u, x[k + 1])
        return run

    timings = interleaved({d: [method(d, i) for i in range(instances)] for d in detectors},
                          warmup=False)
    return {d: t.median / samples for d, t in timings.items()}


def memory(steps: int = 1_000_000, period: int = 10_000, every: int = 100_000) -> list[tuple]:
    """(k, pickled learner bytes, rules, detections) along a stream with a change every
    ``period`` steps (alpha 1.4 <-> 1.3, open loop)."""
    schedule = []
    for i in range(1, steps // period):
        old, new = (1.4, 1.3) if i % 2 else (1.3, 1.4)
        schedule += [[i * period, old], [i * period, new]]
    plant = efuzzy.make("plant", "henon-tv", alpha=schedule)
    model = learner("cusum")
    x, u, rows = np.array([1.0, 0.0]), np.zeros(1), []
    for k in range(steps):
        x_next = plant.step(k, x, u)
        model.learn_one(x, u, x_next)
        x = x_next
        if (k + 1) % every == 0:
            rows.append((f"{k + 1:,}", f"{len(pickle.dumps(model)):,}", model.n_rules,
                         model.n_changes))
    return rows


def _cell(v) -> str:
    return "--" if v is None else str(v)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--detectors", nargs="+", default=[d for d in CHANGE_DETECTORS if d != "off"],
                    choices=[d for d in CHANGE_DETECTORS if d != "off"])
    ap.add_argument("--steps", type=int, default=100_000, help="stationary open-loop steps")
    ap.add_argument("--configs", nargs="+", default=list(CONFIGS),
                    help="open-loop learner configurations, rls_update:rho")
    ap.add_argument("--memory", action="store_true", help="only the 10^6-step memory stream")
    ap.add_argument("--variants", action="store_true",
                    help="only the learner variants on the fault cases")
    ap.add_argument("--quick", action="store_true",
                    help="cusum, 10^4 open-loop steps, two configurations, seeds 0-1")
    ap.add_argument("--out", type=Path, help="also write the tables to this file")
    args = ap.parse_args(argv)
    seeds = 6
    if args.quick:
        args.detectors, args.steps, args.configs, seeds = ["cusum"], 10_000, CONFIGS[:3:2], 2
    before, t0, parts = machine_state(), time.perf_counter(), []

    def emit(text: str) -> None:
        print(text + "\n", flush=True)
        parts.append(text)

    with one_thread():
        if args.variants:
            rows = [[name, *(" / ".join(_cell(fault(
                        params.get("change_detection", "cusum"), case, g,
                        **{k: v for k, v in params.items() if k != "change_detection"})[1])
                        for g in ("fuzzy-lyapunov", "lqr")) for case in FAULTS)]
                    for name, params in VARIANTS.items()]
            emit("Recovery steps after the change (fuzzy-lyapunov / lqr) per learner "
                 "variant:\n\n" + markdown_table(["learner", *FAULTS], rows))
        elif args.memory:
            emit("Memory over 10^6 steps, alpha 1.4 <-> 1.3 every 10^4 steps (cusum):\n\n"
                 + markdown_table(["k", "pickled learner (bytes)", "rules", "detections"],
                                  memory()))
        else:
            henon, lozi = henon_orbit(args.steps), lozi_orbit(args.steps)
            rows = []
            for d in args.detectors:
                counts = [stationary(d, henon, c.split(":")[0], float(c.split(":")[1]))
                          for c in args.configs]
                counts += [stationary(d, lozi, upd, 0.3) for upd in ("winner", "active")]
                loops = closed_loop_alarms(d, seeds)
                rows.append([d, *counts, *(f"{n} (in {r} of {total} runs)"
                                            for n, r, total in loops.values())])
            emit(f"False alarms (detections on stationary data; open loop {args.steps:,} "
                 "steps):\n\n" + markdown_table(
                     ["detector", *(f"henon {c}" for c in args.configs), "lozi winner:0.3",
                      "lozi active:0.3", *loops], rows))
            rows = []
            for d in args.detectors:
                for case in FAULTS:
                    cells = [fault(d, case, g) for g in DESIGNERS]
                    rows.append([d, case, *(" / ".join(_cell(v) for v in c) for c in cells)])
            emit("Abrupt changes: detection delay / recovery steps / detections, from the "
                 "change:\n\n" + markdown_table(["detector", "case", *DESIGNERS], rows))
            per = costs(["off", *args.detectors])
            emit("Cost per learn_one (us, rho = 0.3, active, median of 5 interleaved "
                 "instances):\n\n" + markdown_table(
                     ["detector", "us", "ratio to off"],
                     [[d, us(t), f"{t / per['off']:.2f}"] for d, t in per.items()]))
    if args.out:
        command = "python -m benchmarks.change_detection"
        args.out.write_text(header("Change detection", command, time.perf_counter() - t0,
                                   before) + "\n" + "\n".join(parts) + "\n")


if __name__ == "__main__":
    main()
