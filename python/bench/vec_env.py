"""Environment steps per second of ``CoverageVecEnv`` (B sub-environments
stepped together in Rust) against ``CoverageEnv`` (one, through the
PettingZoo dict API), in one run; numbers for the README, nothing here is a
test.

An env-step is one step of one environment: a ``CoverageVecEnv`` step of
``B`` sub-environments counts ``B``. Each row gives env-steps per wall
second and per CPU second of the process (all its threads): on a shared
machine the first depends on the others' load, the second much less.
Every configuration restarts its episodes every ``--max-steps`` steps
(the cost of a step changes along an episode), and the configurations are
timed in ``--rounds`` interleaved chunks of ``--seconds / --rounds`` each,
so that the machine's load weighs on all alike. Actions are
uniform in ``[-1, 1]`` (drawn before the clock starts) with
``controller="residual"`` (the paper's command plus the action, so the
team keeps covering), and ignored with ``"paper"``.

With ``B = 16`` the batch is also timed with ``COVSIM_LANES=1``: each core
steps a run of the sub-environments, each simulation alone on its core,
instead of every simulation's own parallel loops sharing one pool.

``legacy`` is version 0.2's ``CoverageEnv``: the observation assembled in
numpy from ``Simulation`` read-outs (``agents``, ``local_terms``,
``rotations``, ``patches``), as the issue measured it; kept here only as a
yardstick.

    python python/bench/vec_env.py [--scenes quick,paper-control] [--batches 1,4,16,64]
        [--controllers residual] [--seconds 4] [--rounds 4] [--max-steps 400] [--json FILE]
"""

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

import covsim
from covsim.env import CoverageEnv, CoverageVecEnv

SCENES = Path(__file__).resolve().parents[2] / "scenes"


class LegacyEnv:
    """Version 0.2's step: override, advance, decide, then numpy assembly."""

    def __init__(self, scene, controller, patch=5):
        self.scene = covsim.Scene.from_file(scene)
        sc = self.scene.to_dict()
        self.controller = controller
        self.patch = patch
        self.lo = np.asarray(sc["domain"]["min"], float)
        self.hi = np.asarray(sc["domain"]["max"], float)
        ag = sc["agents"]
        self.range = np.array([a["range"] for a in ag])
        self.vmax = np.array([a["max_speed"] for a in ag])
        self.wmax = np.array([a["max_rate"] for a in ag])
        self.n = len(ag)

    def reset(self):
        self.sim = covsim.Simulation(self.scene)
        self.sim.decide()
        return self.obs()

    def step(self, act):
        sim = self.sim
        e, eff = sim.error, sim.agents["effort"]
        if self.controller != "paper":
            cmd = np.zeros((self.n, 6))
            a = np.clip(act, -1, 1)
            cmd[:, 0:3] = a[:, 0:3] * self.vmax[:, None]
            cmd[:, 4:6] = a[:, 3:5] * self.wmax[:, None]
            if self.controller == "residual":
                cmd += sim.agents["command"]
            sim.override_commands(cmd)
        sim.advance()
        sim.decide()
        rew = (e - sim.error) / sim.e0 - 0.0 * (sim.agents["effort"] - eff)
        return self.obs(), rew

    def obs(self):
        sim, n = self.sim, self.n
        ag = sim.agents
        p = ag["position"]
        parts = [np.clip((p - self.lo) / (self.hi - self.lo), 0, 1), ag["attitude"]]
        mode = np.zeros((n, 4))
        mode[np.arange(n), ag["mode"].astype(int)] = 1
        parts += [mode, sim.local_terms()]
        rot = sim.rotations()
        d = p[None] - p[:, None]
        dist = np.linalg.norm(d, axis=2)
        np.fill_diagonal(dist, np.inf)
        order = np.argsort(dist, axis=1, kind="stable")[:, : n - 1]
        rows = np.arange(n)[:, None]
        body = np.matmul(d[rows, order], rot) / self.range[:, None, None]
        flag = (dist[rows, order] <= self.range[:, None]).astype(float)
        parts.append(np.concatenate([body, flag[:, :, None]], axis=2).reshape(n, -1))
        parts.append(sim.patches(self.patch).reshape(n, -1))
        return np.concatenate(parts, axis=1).astype(np.float32)


class Meter:
    """One configuration: a step function, ``count`` env-steps per call, and
    the wall and CPU time (the process's, every thread) spent in it."""

    def __init__(self, label, b, step, lanes=False):
        self.label, self.b, self.step, self.lanes = label, b, step, lanes
        self.calls, self.wall, self.cpu = 0, 0.0, 0.0

    def run(self, seconds):
        if self.lanes:
            os.environ["COVSIM_LANES"] = "1"
        try:
            t0, c0, k = time.perf_counter(), time.process_time(), 0
            while True:
                for _ in range(5):
                    self.step()
                k += 5
                if time.perf_counter() - t0 >= seconds:
                    break
            self.calls += k
            self.wall += time.perf_counter() - t0
            self.cpu += time.process_time() - c0
        finally:
            os.environ.pop("COVSIM_LANES", None)

    def rates(self):
        return self.b * self.calls / self.wall, self.b * self.calls / max(self.cpu, 1e-9)


def run(scene, controller, batches, seconds, rounds, max_steps, rng):
    path = SCENES / f"{scene}.toml"
    n = covsim.Scene.from_file(path).n_agents
    acts = rng.uniform(-1, 1, (64, n, 5))
    meters = []

    legacy = LegacyEnv(path, controller)
    legacy.reset()
    st = {"k": 0}

    def legacy_step():
        legacy.step(acts[st["k"] % 64])
        st["k"] += 1
        if st["k"] % max_steps == 0:
            legacy.reset()

    meters.append(Meter("legacy (0.2, numpy assembly)", 1, legacy_step))

    env = CoverageEnv(path, controller=controller, max_steps=max_steps)
    env.reset(seed=0)
    names = env.possible_agents
    dicts = [{a: acts[j, i] for i, a in enumerate(names)} for j in range(64)]
    ce = {"k": 0}

    def env_step():
        env.step(dicts[ce["k"] % 64])
        ce["k"] += 1
        if not env.agents:
            env.reset()

    meters.append(Meter("CoverageEnv", 1, env_step))

    sim = {"s": covsim.Simulation(path)}

    def sim_step():
        if sim["s"].step() is not None or sim["s"].steps >= max_steps:
            sim["s"] = covsim.Simulation(path)

    meters.append(Meter("Simulation.step() (paper)", 1, sim_step))

    def vec_meter(b, lanes):
        vec = CoverageVecEnv(path, num_envs=b, controller=controller, seed=0, max_steps=max_steps)
        vec.reset()
        batch = [rng.uniform(-1, 1, (b, n, 5)) for _ in range(8)]
        k = {"k": 0}

        def step():
            vec.step(batch[k["k"] % 8])
            k["k"] += 1

        label = "CoverageVecEnv" + (", a core per run (COVSIM_LANES=1)" if lanes else "")
        return Meter(label, b, step, lanes)

    for b in batches:
        meters.append(vec_meter(b, False))
        if b == 16:
            meters.append(vec_meter(b, True))
    for m in meters:  # warm-up
        m.run(0.05)
        m.calls = 0
        m.wall = m.cpu = 0.0
    for _ in range(rounds):
        for m in meters:
            m.run(seconds / rounds)
    single = meters[1].rates()
    rows = []
    for m in meters:
        w, c = m.rates()
        rows.append({"scene": scene, "controller": controller, "env": m.label, "B": m.b,
                     "env_steps_per_s": w, "per_cpu_s": c,
                     "x_CoverageEnv": w / single[0], "x_CoverageEnv_cpu": c / single[1],
                     "x_legacy": w / meters[0].rates()[0]})
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", default="quick,paper-control")
    ap.add_argument("--batches", default="1,4,16,64")
    ap.add_argument("--controllers", default="residual")
    ap.add_argument("--seconds", type=float, default=4.0, help="per configuration, in all")
    ap.add_argument("--rounds", type=int, default=4, help="rounds of interleaved chunks")
    ap.add_argument("--max-steps", type=int, default=400, help="episode length (all configurations restart)")
    ap.add_argument("--json")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    batches = [int(x) for x in args.batches.split(",")]
    rows = []
    t0 = time.perf_counter()
    load0 = os.getloadavg()[0]
    for scene in args.scenes.split(","):
        for c in args.controllers.split(","):
            for r in run(scene, c, batches, args.seconds, args.rounds, args.max_steps, rng):
                rows.append(r)
                print(f"{r['scene']:14s} {r['controller']:9s} {r['env']:46s} B={r['B']:<3d} {r['env_steps_per_s']:8.0f}/s wall"
                      f" ({r['x_CoverageEnv']:.2f}x CoverageEnv, {r['x_legacy']:.2f}x legacy)"
                      f" {r['per_cpu_s']:8.0f}/CPU-s ({r['x_CoverageEnv_cpu']:.2f}x)", flush=True)
    print(f"({time.perf_counter() - t0:.0f} s; {os.cpu_count()} CPUs; load average {load0:.1f} -> {os.getloadavg()[0]:.1f})")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
