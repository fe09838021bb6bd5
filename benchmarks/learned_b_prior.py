"""Learned input matrix started from a prior mean (docs/notes/plants-control.md, "Two inputs").

SS-FBeM with ``input_model="learned"`` and ``input_matrix=B0``: every rule's ``B^i`` starts
from ``B0`` and is then re-estimated by RLS with the rest of its model. Prints two tables:

1. The 3-D Henon map with a second input on ``x3`` that also couples into ``x1`` (true
   ``B = [[1, 0.5], [0, 0], [0, 1]]``, the plant of ``tests/test_mimo.py``), held at its fixed
   point; rho = 0.3, ``rls_update="active"``, zeta = 1.5, 600 steps, control on [500, 600),
   default (2 %) bands. Per designer and prior (the true ``B``, and the wrong
   ``[[1, 0], [0, 0], [0, 0.5]]``): settling steps, design failures, and, at k = 600, how far
   the rules' ``B^i`` are from the prior (largest entry of ``|B^i - B0|``, over the rules
   active at the last state and over all rules) and from the true ``B`` (active rules).
2. The Henon actuator fault of ``studies/plants.toml`` (at k = 550 the constant 1 -> 0.85 and
   the input gain 1 -> 0.6; 700 steps, control on [500, 700)), fuzzy-lyapunov, rho = 0.3,
   without change detection (forgetting alone; ``benchmarks.change_detection --variants``
   measures detection): learned ``B`` with prior ``e1`` against the known ``B = e1``, each
   at forgetting 1 / 0.95 / 0.9. Steps after the fault to re-enter and hold the band
   (``--`` = not by k = 700), and the active rules' ``B^i`` at the end (the true ``B`` is
   ``0.6 e1``).

    python -m benchmarks.learned_b_prior    # seconds
"""

from __future__ import annotations

from itertools import product

import control
import numpy as np

import efuzzy
from efuzzy.plants import IOSystemPlant

from .harness import one_thread

DESIGNERS = ("fuzzy-lyapunov", "feng-relaxed", "common-p", "lqr")
B_TRUE = np.array([[1.0, 0.5], [0.0, 0.0], [0.0, 1.0]])
PRIORS = {"right": B_TRUE, "wrong": np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 0.5]])}
S = (-1.1 + np.sqrt(1.1**2 + 4 * 1.76)) / 2  # fixed point x1 = x2 = x3 = s (u = 0)
FAULT_AT = 550


def _henon3d_two_inputs(t, x, u, params):
    """The 3-D Henon map (Baier-Klein) with a second input on x3 that also couples into x1."""
    return [1.76 - x[1] ** 2 - 0.1 * x[2] + u[0] + 0.5 * u[1], x[0], x[1] + u[1]]


def _steps(value: int | None, offset: int = 0) -> str:
    return "--" if value is None else str(value - offset)


def two_inputs() -> None:
    """Table 1: the two-input 3-D map, learned B from the right and from a wrong prior."""
    system = control.nlsys(_henon3d_two_inputs, None, inputs=2, states=3, outputs=3, dt=True)
    print("3-D Henon, two inputs, learned B with prior B0 (settling steps, design failures, "
          "max |B^i - B0| over the active / all rules, max |B^i - B| over the active rules)")
    print(f"{'prior':6} {'designer':15} {'settling':>8} {'failures':>8} {'dB0 act':>8} "
          f"{'dB0 all':>8} {'dB act':>8}")
    for prior_name, prior in PRIORS.items():
        for name in DESIGNERS:
            learner = efuzzy.make("learner", "ss-fbem", rho=0.3, rls_update="active",
                                  input_model="learned", input_matrix=prior)
            result = efuzzy.simulate(IOSystemPlant(system, x0=[1.0, 0.0, 0.0]), learner, name,
                                     steps=600, control=(500, 600), setpoint=np.full(3, S))
            m = result.metrics
            rules = learner.rule_base()
            drift = np.abs(rules.B - prior).max(axis=(1, 2))
            x_last = result.trajectory[["x1", "x2", "x3"]].to_numpy()[-1] - S
            active = rules.active(x_last)
            error = np.abs(rules.B[active] - B_TRUE).max()
            print(f"{prior_name:6} {name:15} {_steps(m['settling_steps']):>8} "
                  f"{m['design_failures']:>8} {drift[active].max():>8.3f} {drift.max():>8.3f} "
                  f"{error:>8.3f}")


def actuator_fault() -> None:
    """Table 2: the Henon actuator fault, learned B + prior e1 against the known B = e1."""
    print(f"\nHenon actuator fault at k = {FAULT_AT}, fuzzy-lyapunov, rho = 0.3 (steps after "
          f"the fault; active rules' B^i at k = 700)")
    print(f"{'B':8} {'forgetting':>10} {'steps':>6} {'failures':>8}  B^i (active)")
    for input_model, forgetting in product(("learned", "known"), (1.0, 0.95, 0.9)):
        plant = efuzzy.make("plant", "henon-tv", constant=[[FAULT_AT, 1.0], [FAULT_AT, 0.85]],
                            input_gain=[[FAULT_AT, 1.0], [FAULT_AT, 0.6]])
        learner = efuzzy.make("learner", "ss-fbem", rho=0.3, rls_update="active",
                              forgetting=forgetting, input_model=input_model,
                              input_matrix=[[1.0], [0.0]], change_detection="off")
        result = efuzzy.simulate(plant, learner, "fuzzy-lyapunov", steps=700,
                                 control=(500, 700))
        m = result.metrics
        rules = learner.rule_base()
        x_last = result.trajectory[["x1", "x2"]].to_numpy()[-1]
        b_active = np.round(rules.B[rules.active(x_last)][:, :, 0], 3).tolist()
        after = _steps(m["settling_steps"], FAULT_AT - 500)
        print(f"{input_model:8} {forgetting:>10} {after:>6} {m['design_failures']:>8}  "
              f"{b_active}")


def main() -> None:
    with one_thread():
        two_inputs()
        actuator_fault()


if __name__ == "__main__":
    main()
