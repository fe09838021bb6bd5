"""Change detection: false alarms, detection delays, recovery, cost and memory.

Every detector of ``efuzzy.change`` (the default ``cusum`` and River's ``page-hinkley``,
``adwin``, ``kswin``) on the same cases, through the public API only:

* false alarms: the stationary Henon map streamed open loop (``--steps``, default 10^5), the
  Lozi and 3-D Henon rows of ``studies/plants.toml`` and the measurement-noise row
  (std 0.001) for seeds 0-5, four designers each;
* the abrupt changes of ``studies/faults.toml`` (actuator fault at k = 550, constant jump and
  effectiveness jump at k = 560), four designers: delay of the first detection and steps from
  the change until the state re-enters and holds the 2 % band;
* cost: microseconds per ``learn_one`` (best of 3, BLAS on one thread);
* what each half contributes (``--variants``): no detection; detection with B known;
  detection with B adaptive (the default); detection with B learned from the start;
* memory: a 10^6-step open-loop stream whose alpha switches 1.4 <-> 1.3 every 10^4 steps
  (the orbit stays bounded; switching the constant term 1 <-> 0.85 lets it escape): pickled
  learner size, rules and detections every 10^5 steps (``--memory``).

    python benchmarks/change_detection.py                 # everything but --memory
    python benchmarks/change_detection.py --memory        # the 10^6-step stream
    python benchmarks/change_detection.py --variants      # known / adaptive / learned B
    python benchmarks/change_detection.py --detectors cusum --steps 100000

Prints markdown tables (``--out FILE`` also writes them).
"""

from __future__ import annotations

import argparse
import pickle
import time

import numpy as np
from threadpoolctl import threadpool_limits

import efuzzy
from efuzzy.change import CHANGE_DETECTORS

DESIGNERS = ("fuzzy-lyapunov", "feng-relaxed", "common-p", "lqr")
#: Open-loop learner configurations of the false-alarm table, ``rls_update:rho``.
CONFIGS = ("winner:0.3", "active:0.1", "active:0.3", "active:0.5", "active:0.8")
FAULTS = {
    "actuator fault k = 550": ({"constant": [[550, 1.0], [550, 0.85]],
                                "input_gain": [[550, 1.0], [550, 0.6]]}, 550),
    "constant 1 -> 1.15 k = 560": ({"constant": [[560, 1.0], [560, 1.15]]}, 560),
    "effectiveness 1 -> 0.6 k = 560": ({"input_gain": [[560, 1.0], [560, 0.6]]}, 560),
}


def learner(detector: str, **params):
    return efuzzy.make("learner", "ss-fbem", **{"rho": 0.3, "rls_update": "active",
                                                "change_detection": detector, **params})


def henon_stream(steps: int) -> np.ndarray:
    x = np.empty((steps + 1, 2))
    x[0] = (1.0, 0.0)
    for k in range(steps):
        x[k + 1] = (x[k, 1] + 1.0 - 1.4 * x[k, 0] * x[k, 0], 0.3 * x[k, 0])
    return x


def lozi_stream(steps: int) -> np.ndarray:
    """The ``lozi`` plant's orbit (a = 1.7, b = 0.5, x(0) = [1, 0]), u = 0."""
    plant, u = efuzzy.make("plant", "lozi"), np.zeros(1)
    x = np.empty((steps + 1, 2))
    x[0] = plant.x0
    for k in range(steps):
        x[k + 1] = plant.step(k, x[k], u)
    return x


def stationary(detector: str, steps: int, rls_update: str, rho: float,
               stream=henon_stream) -> tuple[int, int]:
    """Detections and rules after ``steps`` samples of a stationary map (default Henon)."""
    x, u = stream(steps), np.zeros(1)
    model = learner(detector, rls_update=rls_update, rho=rho)
    for k in range(steps):
        model.learn_one(x[k], u, x[k + 1])
    return model.n_changes, model.n_rules


def closed_loop_alarms(detector: str) -> dict[str, tuple[int, int]]:
    """(detections, runs with a detection) on the stationary closed-loop rows."""
    cases = {
        "lozi, fixed point (4 designers)": [
            dict(plant="lozi", setpoint=[0.45454545, 0.22727273], designer=d)
            for d in DESIGNERS],
        "henon-3d, fixed point (4 designers)": [
            dict(plant="henon-3d", setpoint=[0.88614066] * 3, designer=d) for d in DESIGNERS],
        "henon, noise 0.001, seeds 0-5 (24 runs)": [
            dict(plant="henon", measurement_noise=0.001, seed=s, designer=d)
            for d in DESIGNERS for s in range(6)],
    }
    out = {}
    for name, runs in cases.items():
        counts = []
        for run in runs:
            run = dict(run)
            res = efuzzy.simulate(run.pop("plant"), learner(detector), run.pop("designer"),
                                  "clarabel-direct", steps=600, control=(500, 600), **run)
            counts.append(res.metrics["detections"])
        out[name] = (int(sum(counts)), int(np.count_nonzero(counts)))
    return out


VARIANTS = {
    "no detection, B known": {"change_detection": "off", "input_model": "known"},
    "detection, B known": {"input_model": "known"},
    "detection, B adaptive (default)": {},
    "detection, B learned from the start (prior e1)": {"input_model": "learned",
                                                        "input_matrix": [[1.0], [0.0]]},
}


def fault(detector: str, case: str, designer: str, **params) -> tuple[int | None, int | None,
                                                                         int]:
    """(detection delay, recovery steps, detections) of one fault case."""
    schedule, change_at = FAULTS[case]
    res = efuzzy.simulate(efuzzy.make("plant", "henon-tv", **schedule),
                          learner(detector, **params), designer, "clarabel-direct", steps=700,
                          control=(500, 700))
    traj, settled = res.trajectory, res.metrics["settling_steps"]
    hits = traj["k"][(traj["detections"] > 0) & (traj["k"] >= change_at)]
    delay = int(hits.iloc[0] - change_at) if len(hits) else None
    recovery = None if settled is None else 500 + settled - change_at
    return delay, recovery, res.metrics["detections"]


def cost(detector: str, samples: int = 5000) -> float:
    """Microseconds per learn_one on the Henon attractor (rho = 0.3, active), best of 3."""
    x, u = henon_stream(3000 + samples), np.zeros(1)
    best = np.inf
    for _ in range(3):
        model = learner(detector)
        for k in range(3000):
            model.learn_one(x[k], u, x[k + 1])
        t = time.perf_counter()
        for k in range(3000, 3000 + samples):
            model.learn_one(x[k], u, x[k + 1])
        best = min(best, (time.perf_counter() - t) / samples * 1e6)
    return best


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
            rows.append((k + 1, len(pickle.dumps(model)), model.n_rules, model.n_changes))
    return rows


def table(header: list[str], rows: list[list]) -> str:
    def fmt(v):
        return "--" if v is None else f"{v:.1f}" if isinstance(v, float) else str(v)
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--detectors", nargs="+", default=[d for d in CHANGE_DETECTORS if d != "off"])
    ap.add_argument("--steps", type=int, default=100_000, help="stationary open-loop steps")
    ap.add_argument("--configs", nargs="+", default=list(CONFIGS),
                    help="open-loop learner configurations, rls_update:rho")
    ap.add_argument("--memory", action="store_true", help="only the 10^6-step memory stream")
    ap.add_argument("--variants", action="store_true",
                    help="only the learner variants on the fault cases")
    ap.add_argument("--out", help="also write the tables to this file")
    args = ap.parse_args()
    parts = []

    def emit(text: str) -> None:
        print(text + "\n", flush=True)
        parts.append(text)

    with threadpool_limits(1):
        if args.variants:
            rows = []
            for name, params in VARIANTS.items():
                params = dict(params)
                detector = params.pop("change_detection", "cusum")
                rows.append([name, *(" / ".join(
                    str(fault(detector, case, g, **params)[1] or "--")
                    for g in ("fuzzy-lyapunov", "lqr")) for case in FAULTS)])
            emit("Recovery steps after the change (fuzzy-lyapunov / lqr) per learner variant:"
                 "\n\n" + table(["learner", *FAULTS], rows))
        elif args.memory:
            rows = memory()
            emit("Memory over 10^6 steps, alpha 1.4 <-> 1.3 every 10^4 steps (cusum):\n\n"
                 + table(["k", "pickled learner (bytes)", "rules", "detections"], rows))
        else:
            rows = []
            for d in args.detectors:
                counts = [stationary(d, args.steps, c.split(":")[0], float(c.split(":")[1]))[0]
                          for c in args.configs]
                lozi = [stationary(d, args.steps, upd, 0.3, lozi_stream)[0]
                        for upd in ("winner", "active")]
                loops = closed_loop_alarms(d)
                rows.append([d, *counts, *lozi,
                             *(f"{n} ({r} runs)" for n, r in loops.values())])
            emit(f"False alarms (detections on stationary data; open loop {args.steps} Henon "
                 "steps):\n\n" + table(
                     ["detector", *(f"open loop {c}" for c in args.configs),
                      "lozi open loop winner:0.3", "lozi open loop active:0.3",
                      *closed_loop_names()], rows))
            rows = []
            for d in args.detectors:
                for case in FAULTS:
                    cells = [fault(d, case, g) for g in DESIGNERS]
                    rows.append([d, case, *(f"{c[0] if c[0] is not None else '--'} / "
                                            f"{c[1] if c[1] is not None else '--'} / {c[2]}"
                                            for c in cells)])
            emit("Abrupt changes: detection delay / recovery steps / detections, from the "
                 "change:\n\n" + table(["detector", "case", *DESIGNERS], rows))
            emit("Cost per learn_one (us, rho = 0.3, active, best of 3):\n\n" + table(
                ["detector", "us"], [[d, cost(d)] for d in ("off", *args.detectors)]))
    if args.out:
        with open(args.out, "w") as fh:
            fh.write("\n\n".join(parts) + "\n")


def closed_loop_names() -> list[str]:
    return ["lozi (4 designers)", "henon-3d (4)", "noise 0.001, seeds 0-5 (24)"]


if __name__ == "__main__":
    main()
