"""Table 2's twelve (rho, zeta) pairs: actuator limits ``+-zeta`` against ``input_mode``.

Three ways to keep the Henon controller's input within ``zeta``:

* ``linear`` -- the paper's eq. (LMIxxxx): ``||K^i x(k)|| <= zeta``, the offset on top;
* ``total`` -- ``input_mode="total"``: ``||K^i x(k) + u0^i|| <= zeta`` by designing with
  ``zeta - ||u0^i||``;
* ``limits`` -- ``input_limits = [(-zeta, zeta)]`` declared to the loop: the design bounds the
  total local input inside the box, and the commanded input is clipped to it (a clipped step
  is counted and never certified).

Usage: ``python -m benchmarks.input_limits`` (prints a Markdown table).
"""

from __future__ import annotations

import efuzzy

RHOS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
ZETAS = (1.5, 1.1)
BANDS = (0.0256, 0.0077)


def run(rho: float, zeta: float, mode: str) -> dict:
    learner = efuzzy.make("learner", "ss-fbem", rho=rho, rls_update="active")
    designer = efuzzy.make("designer", "fuzzy-lyapunov", zeta=zeta,
                           input_mode="total" if mode == "total" else "linear")
    limits = [(-zeta, zeta)] if mode == "limits" else None
    res = efuzzy.simulate("henon", learner, designer, "clarabel-direct", steps=700,
                          control=(500, 600), bands=BANDS, input_limits=limits)
    return res.metrics


def _cell(m: dict) -> str:
    settle = "--" if m["settling_steps"] is None else str(m["settling_steps"])
    return (f"{settle} / {m['energy']:.3f} / {m['max_abs_u']:.3f} / "
            f"{m['certified_fraction']:.2f} / {m['saturated_steps']}")


def main() -> None:
    modes = ("linear", "total", "limits")
    print("| rho | zeta | " + " | ".join(modes) + " |")
    print("|---|---|" + "---|" * len(modes))
    for zeta in ZETAS:
        for rho in RHOS:
            cells = [_cell(run(rho, zeta, mode)) for mode in modes]
            print(f"| {rho} | {zeta} | " + " | ".join(cells) + " |", flush=True)
    print("\ncells: settling steps / energy / max |u| / certified fraction / saturated steps")


if __name__ == "__main__":
    main()
