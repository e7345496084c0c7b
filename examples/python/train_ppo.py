"""Train a shared PPO policy for every UAV with stable-baselines3 through the
batched environment ``covsim.env.CoverageVecEnv`` (``B`` simulations stepped
together in Rust; every agent of every simulation is one policy slot), then
evaluate it on held-out seeds next to random actions and the paper's
controller.

    pip install ./python torch stable-baselines3
    python examples/python/train_ppo.py --controller residual --timesteps 200000 --out runs/rl/residual
    python examples/python/train_ppo.py --smoke        # a few hundred steps, as CI runs it

Writes into ``--out``: ``progress.json`` (the learning curve: mean return of
the episodes finished in each rollout, per agent-step), ``model.zip``, and
``eval.json``: per evaluation seed, the coverage ``1 - E/E0`` reached at the
end of the episode and the command chatter (mean ``|Δ(u, v, w)|`` between
consecutive steps, m/s) of the trained policy, of random actions (on the
same controller) and of the paper's controller. ``examples/python/rl_report.py``
turns such folders into ``docs/rl.md``.

The scene is ``scenes/quick.toml`` (two agents, 40 × 40 × 20 m) unless
``--scene`` says otherwise; an episode is ``--max-steps`` steps of 0.1 s.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def evaluate(scene, controller, policy, seeds, max_steps, reward_scale):
    """``1 - E/E0`` at the episode's end and the chatter, per seed, with
    ``policy(obs (B, N, D)) -> actions (B, N, 5)`` (``None``: zero actions)."""
    from covsim.env import CoverageVecEnv

    vec = CoverageVecEnv(scene, num_envs=len(seeds), controller=controller, max_steps=max_steps,
                         reward_scale=reward_scale)
    # Sub-environment b of seed s is seeded s + b: consecutive seeds.
    obs = vec.reset(seed=seeds[0])
    prev = None
    b = vec.num_envs
    dt = vec.base_scene.dt
    jerk, steps, effort = np.zeros(b), np.zeros(b), np.zeros(b)
    coverage = np.full(b, np.nan)
    track = [vec.sims[0].agents["position"].tolist()]  # the first seed's episode, step by step
    while np.isnan(coverage).any():
        act = np.zeros((b, vec.n_agents, 5)) if policy is None else policy(obs)
        obs, _, term, trunc, info = vec.step(act)
        live = np.isnan(coverage)
        lin = info["command"][:, :, :3]
        if prev is not None:
            jerk += live * np.linalg.norm(lin - prev, axis=2).mean(axis=1)
            steps += live
        prev = lin
        # The effort rate |u|+|v|+|w|+|r|+|s| of the applied commands, per agent.
        c = info["command"]
        effort += live * dt * (np.abs(c[:, :, :3]).sum(axis=2) + np.abs(c[:, :, 4:]).sum(axis=2)).mean(axis=1)
        ended = (term | trunc) & live
        if live[0] and not ended[0]:
            track.append(vec.sims[0].agents["position"].tolist())
        coverage[ended] = 1.0 - info["error_norm"][ended]
    return {
        "seeds": list(seeds),
        "coverage": coverage.tolist(),
        "chatter": (jerk / np.maximum(steps, 1)).tolist(),
        "effort": effort.tolist(),
        "track": track,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default=str(ROOT / "scenes" / "quick.toml"))
    ap.add_argument("--controller", default="residual", choices=["none", "residual"])
    ap.add_argument("--timesteps", type=int, default=200_000, help="agent-steps of training")
    ap.add_argument("--num-envs", type=int, default=8, help="simulations stepped together")
    ap.add_argument("--max-steps", type=int, default=400, help="steps per episode")
    ap.add_argument("--reward-scale", type=float, default=100.0)
    ap.add_argument("--effort-weight", type=float, default=0.0, help="reward penalty per unit of effort")
    ap.add_argument("--eval-only", action="store_true", help="evaluate --out's model.zip again")
    ap.add_argument("--n-steps", type=int, default=128, help="PPO rollout length per slot")
    ap.add_argument("--defaults", action="store_true", help="PPO's default hyper-parameters (n_steps 2048 …)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--eval-seeds", type=int, default=16)
    ap.add_argument("--out", default=str(ROOT / "runs" / "rl" / "run"))
    ap.add_argument("--smoke", action="store_true", help="a few hundred steps (CI)")
    args = ap.parse_args()
    if args.smoke:
        args.timesteps, args.num_envs, args.max_steps, args.n_steps, args.eval_seeds = 256, 2, 40, 32, 2

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecMonitor

    from covsim.env import CoverageVecEnv

    torch.set_num_threads(1)  # the simulations take the cores
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    vec = CoverageVecEnv(args.scene, num_envs=args.num_envs, controller=args.controller,
                         max_steps=args.max_steps, reward_scale=args.reward_scale,
                         effort_weight=args.effort_weight, seed=args.seed)
    venv = VecMonitor(vec.to_sb3())
    curve = []

    class Curve(BaseCallback):
        def _on_rollout_end(self) -> None:
            buf = self.model.ep_info_buffer
            if buf:
                curve.append({
                    "timesteps": int(self.num_timesteps),
                    "episode_return": float(np.mean([e["r"] for e in buf])) / args.reward_scale,
                    "episodes": len(buf),
                    "wall_s": time.perf_counter() - t0,
                })

        def _on_step(self) -> bool:
            return True

    if args.defaults:
        kw = {}
    else:
        kw = dict(n_steps=args.n_steps, batch_size=256, n_epochs=5, gamma=0.995, gae_lambda=0.95,
                  learning_rate=3e-4, ent_coef=0.0)
    if args.eval_only:
        model = PPO.load(out / "model.zip", device="cpu")
        old = json.loads((out / "progress.json").read_text())
        curve, train_s = old["curve"], old["meta"]["train_seconds"]
    else:
        model = PPO("MlpPolicy", venv, seed=args.seed, device="cpu", verbose=0, **kw)
        t0 = time.perf_counter()
        model.learn(args.timesteps, callback=Curve())
        train_s = time.perf_counter() - t0
        model.save(out / "model.zip")

    def policy(obs):
        flat = obs.reshape(-1, obs.shape[-1])
        a, _ = model.predict(flat, deterministic=True)
        return a.reshape(obs.shape[0], obs.shape[1], 5)

    rng = np.random.default_rng(12345)
    seeds = list(range(10_000, 10_000 + args.eval_seeds))  # none used in training
    t1 = time.perf_counter()
    ev = {
        "trained": evaluate(args.scene, args.controller, policy, seeds, args.max_steps, 1.0),
        "random": evaluate(args.scene, args.controller, lambda o: rng.uniform(-1, 1, o.shape[:2] + (5,)),
                           seeds, args.max_steps, 1.0),
        "paper": evaluate(args.scene, "paper", None, seeds, args.max_steps, 1.0),
    }
    if args.eval_only:
        meta = old["meta"]
        meta.update(eval_seconds=time.perf_counter() - t1)
    else:
        meta = {k: v for k, v in vars(args).items()}
        meta.update(train_seconds=train_s, eval_seconds=time.perf_counter() - t1, cpus=os.cpu_count(),
                    ppo=kw or "defaults")
    (out / "progress.json").write_text(json.dumps({"meta": meta, "curve": curve}, indent=1))
    (out / "eval.json").write_text(json.dumps(ev, indent=1))
    for k, v in ev.items():
        c = np.array(v["coverage"])
        print(f"{k:8s} coverage {c.mean():.3f} ± {c.std(ddof=1) if len(c) > 1 else 0:.3f} "
              f"(n={len(c)}), chatter {np.mean(v['chatter']):.3f} m/s, effort {np.mean(v['effort']):.1f}")
    print(f"trained {meta['timesteps']} agent-steps in {train_s:.0f} s -> {out}")


if __name__ == "__main__":
    main()
