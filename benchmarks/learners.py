"""Every registered learner on the paper's two Henon protocols, with its default settings.

Table 1 protocol: Henon map (alpha 1.4, beta 0.3, x0 = [1, 0], u = 0), k_f = 500, a-priori
one-step prediction, eq. (rmsee) (:func:`efuzzy.prediction.predict_stream`), with the cost per
sample (predict + learn + the plant step, after a warm-up run). Table 2 protocol: the same
map, controller on for 500 <= k < 600 (700 steps), the paper's 2 % bands (0.0256, 0.0077),
solver clarabel-direct, for each designer given (fuzzy-lyapunov with zeta = 1.5 by default)
(:func:`efuzzy.simulate`).

    python -m benchmarks.learners                          # both tables, fuzzy-lyapunov
    python -m benchmarks.learners --designers fuzzy-lyapunov lqr

ss-fbem runs with the settings of studies/table2.toml (rho = 0.1 here, rls_update = "active")
in the closed loop and its defaults (rho = 0.3) in Table 1; the oracle sees the plant and is a
reference, not a learner.
"""

from __future__ import annotations

import argparse
from functools import partial

import efuzzy
from efuzzy.prediction import predict_stream

from .harness import one_thread, timed

#: label -> (registry name, Table 1 parameters, closed-loop parameters); a None entry is left
#: out of that table.
LEARNERS = {
    "ss-fbem": ("ss-fbem", {}, {"rho": 0.1, "rls_update": "active"}),
    "rls-affine": ("rls-affine", {}, {}),
    "rls-affine (λ = 0.9)": ("rls-affine", None, {"forgetting": 0.9}),
    "ets": ("ets", {}, {}),
    "sindy": ("sindy", {}, {}),
    "oracle": ("oracle", {"plant": "henon"}, {"plant": "henon"}),
}


def table1() -> list[tuple]:
    rows = []
    for name, params, _ in LEARNERS.values():
        if params is None:
            continue
        predict_stream("henon", efuzzy.make("learner", name, **params), 30)  # warm-up
        learner = efuzzy.make("learner", name, **params)
        seconds, result = timed(partial(predict_stream, "henon", learner, 500, history=False))
        us = 1e6 * seconds / 501
        rows.append((name, result.metrics["rules"], result.metrics["rmse"], us))
    return rows


def table2(designer: str) -> list[tuple]:
    rows = []
    design = {} if designer == "lqr" else {"zeta": 1.5}
    for label, (name, _, params) in LEARNERS.items():
        m = efuzzy.simulate("henon", efuzzy.make("learner", name, **params),
                            efuzzy.make("designer", designer, **design), "clarabel-direct",
                            steps=700, control=(500, 600), bands=[0.0256, 0.0077]).metrics
        rows.append((label, designer, m["settling_steps"], m["energy"], m["max_abs_u"],
                     m["certified_fraction"], m["rules"]))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--designers", nargs="+", default=["fuzzy-lyapunov"])
    args = parser.parse_args()
    with one_thread():
        print("| learner | rules | one-step error (rmsee) | µs / sample |")
        print("| --- | --- | --- | --- |")
        for name, rules, err, us in table1():
            print(f"| {name} | {rules} | {err:.3g} | {us:.0f} |")
        print()
        print("| learner | designer | settling steps | energy | max abs u | certified | rules |")
        print("| --- | --- | --- | --- | --- | --- | --- |")
        for designer in args.designers:
            for name, d, settle, energy, peak, cert, rules in table2(designer):
                settle = "--" if settle is None else settle
                print(f"| {name} | {d} | {settle} | {energy:.3f} | {peak:.3f} | {cert:.2f} "
                      f"| {rules} |")


if __name__ == "__main__":
    main()
