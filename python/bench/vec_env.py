"""Environment steps per second of ``CoverageVecEnv`` (B sub-environments
stepped together in Rust) against ``CoverageEnv`` (one, through the
PettingZoo dict API), in one run; numbers for the README, nothing here is a
test.

An env-step is one step of one environment: a ``CoverageVecEnv`` step of
``B`` sub-environments counts ``B``. Each configuration is stepped for at
least ``--seconds`` after a warm-up, from a seeded reset; actions are
uniform in ``[-1, 1]`` (drawn before the clock starts) with
``controller="residual"`` (the paper's command plus the action, so the
team keeps covering), and ignored with ``"paper"``.

``legacy`` is version 0.2's ``CoverageEnv``: the observation assembled in
numpy from ``Simulation`` read-outs (``agents``, ``local_terms``,
``rotations``, ``patches``), as the issue measured it; kept here only as a
yardstick.

    python python/bench/vec_env.py [--scenes quick,paper-control] [--batches 1,4,16,64]
        [--controllers residual] [--seconds 4] [--json FILE]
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


def timed(step, seconds, warm=20):
    for _ in range(warm):
        step()
    n, t0 = 0, time.perf_counter()
    while True:
        for _ in range(10):
            step()
        n += 10
        dt = time.perf_counter() - t0
        if dt >= seconds:
            return n / dt


def run(scene, controller, batches, seconds, rng):
    path = SCENES / f"{scene}.toml"
    rows = []
    n = covsim.Scene.from_file(path).n_agents
    acts = rng.uniform(-1, 1, (64, n, 5))

    legacy = LegacyEnv(path, controller)
    legacy.reset()
    k = iter(range(10**9))
    rate = timed(lambda: legacy.step(acts[next(k) % 64]), seconds)
    rows.append({"scene": scene, "controller": controller, "env": "legacy (0.2, numpy assembly)", "B": 1, "env_steps_per_s": rate})

    env = CoverageEnv(path, controller=controller)
    env.reset(seed=0)
    names = env.possible_agents
    dicts = [{a: acts[j, i] for i, a in enumerate(names)} for j in range(64)]
    k = iter(range(10**9))
    rate = timed(lambda: env.step(dicts[next(k) % 64]), seconds)
    rows.append({"scene": scene, "controller": controller, "env": "CoverageEnv", "B": 1, "env_steps_per_s": rate})
    single = rate

    sim = covsim.Simulation(path)
    rate = timed(lambda: sim.step(), seconds)
    rows.append({"scene": scene, "controller": "paper", "env": "Simulation.step()", "B": 1, "env_steps_per_s": rate})

    for b in batches:
        vec = CoverageVecEnv(path, num_envs=b, controller=controller, seed=0)
        vec.reset()
        batch = [rng.uniform(-1, 1, (b, n, 5)) for _ in range(8)]
        k = iter(range(10**9))
        rate = b * timed(lambda: vec.step(batch[next(k) % 8]), seconds / 2, warm=3)
        rows.append({"scene": scene, "controller": controller, "env": "CoverageVecEnv", "B": b, "env_steps_per_s": rate, "x_CoverageEnv": rate / single})
        del vec
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", default="quick,paper-control")
    ap.add_argument("--batches", default="1,4,16,64")
    ap.add_argument("--controllers", default="residual")
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--json")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    batches = [int(x) for x in args.batches.split(",")]
    rows = []
    t0 = time.perf_counter()
    for scene in args.scenes.split(","):
        for c in args.controllers.split(","):
            for r in run(scene, c, batches, args.seconds, rng):
                rows.append(r)
                x = f"  {r['x_CoverageEnv']:.2f}x" if "x_CoverageEnv" in r else ""
                print(f"{r['scene']:14s} {r['controller']:9s} {r['env']:30s} B={r['B']:<3d} {r['env_steps_per_s']:9.0f} env-steps/s{x}", flush=True)
    print(f"({time.perf_counter() - t0:.0f} s; {os.cpu_count()} CPUs; load {os.getloadavg()[0]:.1f})")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
