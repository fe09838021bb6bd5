"""efuzzy.OnlineController inside your own ``env.step`` loop: Pendulum-v1 at its real rate.

The loop belongs to you: read the observation, map it to the state, ask the controller for an
input, send it to the environment, sleep to the next tick of the sampling period
(``dt = 0.05`` s for Pendulum-v1, 20 Hz). The controller learns the pendulum open loop
(``control=False``: it returns zeros) for the first ``learn_steps`` steps, then designs and
applies its certified PDC law within a per-step ``deadline``.

    python examples/online_pendulum.py                 # 700 steps at 20 Hz: 35 s
    python examples/online_pendulum.py --fast          # the same loop without sleeping
    python examples/online_pendulum.py --deadline 0.005
"""

from __future__ import annotations

import argparse
import math
import time
from typing import Any

import gymnasium as gym
import numpy as np
from threadpoolctl import threadpool_limits

import efuzzy
from efuzzy.metrics import settling_steps


def observation_to_state(obs: np.ndarray) -> np.ndarray:
    """Pendulum-v1 observes ``(cos th, sin th, w)``; the state is ``(th, w)``, th = 0 upright."""
    cos_th, sin_th, w = (float(v) for v in obs)
    return np.array([math.atan2(sin_th, cos_th), w])


def make_learner() -> efuzzy.Learner:
    """The learner of ``studies/pendulum.toml``."""
    return efuzzy.make(
        "learner", "ss-fbem", rho=0.2,
        input_matrix=[[0.0075], [0.15]],  # sampled B: w' = w + 0.75 sin th + 0.15 u
        coordinates="minmax", bounds=[[-math.pi, math.pi], [-8.0, 8.0]],
        rls_update="active")


def make_controller(env: gym.Env, deadline: float | None) -> efuzzy.OnlineController:
    """The study's learner and designer, with the limits of the action space."""
    space = env.action_space
    limits = list(zip(space.low.tolist(), space.high.tolist(), strict=True))  # [(-2, 2)]
    return efuzzy.OnlineController(make_learner(), "fuzzy-lyapunov", input_limits=limits,
                                   deadline=deadline, fallback="withhold")


def run(steps: int = 700, learn_steps: int = 500, deadline: float | None = 0.02,
        realtime: bool = True, start: tuple[float, float] = (0.3, 0.0),
        seed: int = 0) -> dict[str, Any]:
    """Run the loop; return what it measured (see :func:`report`)."""
    env = gym.make("Pendulum-v1", max_episode_steps=steps)
    env.reset(seed=seed)
    env.unwrapped.state = np.array(start)  # start near the top, at rest
    obs = np.array([math.cos(start[0]), math.sin(start[0]), start[1]])
    period = env.unwrapped.dt  # 0.05 s
    ctl = make_controller(env, deadline)
    latency, overruns = [], 0
    tick = start_time = time.perf_counter()
    with threadpool_limits(1):  # small dense solves: one BLAS thread is the fast setting
        for k in range(steps):
            x = observation_to_state(obs)
            u = ctl.step(x, control=k >= learn_steps)  # learn, then design and control
            obs, _, terminated, truncated, _ = env.step(u.astype(np.float32))
            latency.append(ctl.step_time)
            if realtime:  # sleep to the next tick; a step that took longer overruns the period
                tick += period
                slack = tick - time.perf_counter()
                if slack > 0:
                    time.sleep(slack)
                else:
                    overruns += 1
                    tick = time.perf_counter()
            if terminated or truncated:
                break
    elapsed = time.perf_counter() - start_time
    env.close()
    log = ctl.log
    window = log[log["k"] >= learn_steps]
    states = window[["x1", "x2"]].to_numpy()
    return {
        "steps": len(log), "control_steps": len(window),
        "settling_steps": settling_steps(states, [0.05, 0.1]) if len(states) else None,
        "max_abs_u": float(np.abs(log["u1"]).max()),
        "saturated_steps": ctl.saturated_steps,
        "deadline_misses": ctl.deadline_misses, "overruns": overruns,
        "latency": np.array(latency), "log": log, "period": period, "elapsed": elapsed,
    }


def report(res: dict[str, Any]) -> str:
    """The run in a few lines: settling, input, deadline misses and step latency."""
    lat = 1e3 * res["latency"]
    on = 1e3 * res["latency"][-res["control_steps"]:] if res["control_steps"] else lat[:0]

    def stats(t: np.ndarray) -> str:
        if not len(t):
            return "no steps"
        return (f"p50 {np.percentile(t, 50):.2f} ms, p99 {np.percentile(t, 99):.2f} ms, "
                f"max {t.max():.2f} ms")

    return "\n".join([
        f"steps: {res['steps']} ({res['control_steps']} with control on) in "
        f"{res['elapsed']:.1f} s",
        f"settled (|th| <= 0.05, |w| <= 0.1) after {res['settling_steps']} steps of control",
        f"max |u| = {res['max_abs_u']:.3f}, saturated steps: {res['saturated_steps']}",
        f"deadline misses: {res['deadline_misses']}, period overruns: {res['overruns']} "
        f"(period {1e3 * res['period']:.0f} ms)",
        f"step latency, learning only: {stats(lat[:len(lat) - len(on)])}",
        f"step latency, control on:    {stats(on)}",
    ])


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fast", action="store_true", help="do not sleep to the period")
    parser.add_argument("--deadline", type=float, default=0.02,
                        help="seconds allowed for one step's design (default 0.02)")
    parser.add_argument("--steps", type=int, default=700)
    args = parser.parse_args(argv)
    print(report(run(args.steps, deadline=args.deadline, realtime=not args.fast)))


if __name__ == "__main__":
    main()
