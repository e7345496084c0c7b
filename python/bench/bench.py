"""Speed of covsim from Python (numbers for the README; nothing here is a test).

1. The Python overhead of ``Simulation.step()`` on ``paper-control``: two
   identical simulations step the same instants, one with ``step(n)`` (the
   loop in Rust: the step's Rust time) and one with ``n`` calls of
   ``step()`` from Python; chunks alternate between them, and the overhead
   is the extra time of the calls over the Rust time. On a shared machine
   that difference is within the noise, so the cost of a call that does no
   work (a stopped run) is measured too.
2. ``CoverageEnv`` steps per second for 3 agents (``paper-control``) and 64
   agents (``swarm-64``), with random actions (``controller="none"``) and with
   the paper's automaton (``controller="paper"``), next to the bare
   ``Simulation.step()`` rate of the same scene.

    python python/bench/bench.py [--chunks 6] [--chunk-steps 1500] [--env-steps 1500,150]
"""

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

import covsim
from covsim.env import CoverageEnv

SCENES = Path(__file__).resolve().parents[2] / "scenes"


def overhead(chunks: int, n: int) -> dict:
    scene = covsim.Scene.from_file(SCENES / "paper-control.toml")
    rust, calls = covsim.Simulation(scene), covsim.Simulation(scene)
    t_rust, t_calls = [], []
    for c in range(chunks):
        order = [(rust, t_rust, True), (calls, t_calls, False)]
        if c % 2:
            order.reverse()
        for sim, out, one_call in order:
            t0 = time.perf_counter()
            if one_call:
                sim.step(n)
            else:
                step = sim.step
                for _ in range(n):
                    step()
            out.append(time.perf_counter() - t0)
    assert rust.steps == calls.steps and np.array_equal(rust.field, calls.field)
    ratios = [b / a - 1.0 for a, b in zip(t_rust, t_calls)]
    return {
        "steps": rust.steps,
        "rust_us_per_step": 1e6 * sum(t_rust) / (chunks * n),
        "calls_us_per_step": 1e6 * sum(t_calls) / (chunks * n),
        "overhead_total": sum(t_calls) / sum(t_rust) - 1.0,
        "overhead_median_chunk": statistics.median(ratios),
    }


def call_cost(calls: int = 200_000) -> float:
    """Seconds per ``step()`` call that does no simulation work: a run already
    stopped at its horizon still crosses the boundary, releases and re-takes
    the GIL and returns its stop reason."""
    sim = covsim.Simulation(SCENES / "quick.toml")
    sim.run(t_max=0.1)
    step = sim.step
    t0 = time.perf_counter()
    for _ in range(calls):
        step()
    return (time.perf_counter() - t0) / calls


def env_rate(scene: str, controller: str, steps: int, seed: int = 0) -> float:
    env = CoverageEnv(SCENES / scene, controller=controller)
    env.reset(seed=seed)
    spaces = [env.action_space(a) for a in env.possible_agents]
    for i, sp in enumerate(spaces):
        sp.seed(i)
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step({a: sp.sample() for a, sp in zip(env.possible_agents, spaces)})
    return steps / (time.perf_counter() - t0)


def sim_rate(scene: str, steps: int) -> float:
    sim = covsim.Simulation(SCENES / scene)
    t0 = time.perf_counter()
    sim.step(steps)
    return steps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--chunks", type=int, default=6)
    ap.add_argument("--chunk-steps", type=int, default=1500)
    ap.add_argument("--env-steps", default="1500,150", help="env steps for 3 and 64 agents")
    args = ap.parse_args()

    o = overhead(args.chunks, args.chunk_steps)
    print(f"paper-control, {o['steps']} steps each way from t = 0:")
    print(f"  step(n), the loop in Rust:     {o['rust_us_per_step']:8.1f} us/step")
    print(f"  n x step() from Python:        {o['calls_us_per_step']:8.1f} us/step")
    print(
        f"  Python overhead per step():    {100 * o['overhead_total']:+.2f} % of the Rust time"
        f" (median over chunks {100 * o['overhead_median_chunk']:+.2f} %)"
    )
    c = call_cost()
    print(
        f"  cost of one step() call alone: {1e6 * c:8.2f} us"
        f" = {100 * c / (1e-6 * o['rust_us_per_step']):.2f} % of the Rust step"
    )
    n3, n64 = (int(x) for x in args.env_steps.split(","))
    print()
    print("| scene | agents | Simulation.step() steps/s | CoverageEnv none steps/s | CoverageEnv paper steps/s |")
    print("|---|---:|---:|---:|---:|")
    for scene, agents, n in (("paper-control.toml", 3, n3), ("swarm-64.toml", 64, n64)):
        s = sim_rate(scene, n)
        e_none = env_rate(scene, "none", n)
        e_paper = env_rate(scene, "paper", n)
        print(f"| {scene[:-5]} | {agents} | {s:,.0f} | {e_none:,.0f} | {e_paper:,.0f} |")


if __name__ == "__main__":
    main()
