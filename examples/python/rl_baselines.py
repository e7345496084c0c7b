"""Evaluate the scene controllers (the paper's and the baselines of
docs/baselines.md) on the held-out seeds of examples/python/train_ppo.py,
with the same measures, for docs/rl.md's comparison.

    python examples/python/rl_baselines.py --out runs/rl/baselines

Writes ``eval.json`` into ``--out``: per controller kind, what
``train_ppo.evaluate`` gives (per seed: the coverage ``1 - E/E0`` at the
episode's end, the command chatter and the effort), and ``meta`` (the
scene, seeds, episode length and wall time). Actions are ignored by these
controllers: each flies the episode as ``[controller] kind`` would.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parent))

from train_ppo import evaluate  # noqa: E402

KINDS = ["paper", "lawnmower", "random", "global_only", "lloyd"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default=str(ROOT / "scenes" / "quick.toml"))
    ap.add_argument("--max-steps", type=int, default=400)
    ap.add_argument("--eval-seeds", type=int, default=16)
    ap.add_argument("--kinds", default=",".join(KINDS))
    ap.add_argument("--out", default=str(ROOT / "runs" / "rl" / "baselines"))
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    seeds = list(range(10_000, 10_000 + args.eval_seeds))  # train_ppo.py's held-out seeds
    ev, wall = {}, {}
    for kind in args.kinds.split(","):
        t0 = time.perf_counter()
        ev[kind] = evaluate(args.scene, kind, None, seeds, args.max_steps, 1.0)
        wall[kind] = time.perf_counter() - t0
        print(f"{kind:12s} coverage {sum(ev[kind]['coverage']) / len(seeds):.3f} ({wall[kind]:.0f} s)", flush=True)
    meta = {"scene": args.scene, "seeds": seeds, "max_steps": args.max_steps, "wall_seconds": wall,
            "cpus": os.cpu_count(), "load": os.getloadavg()[0]}
    (out / "eval.json").write_text(json.dumps({"meta": meta, "eval": ev}, indent=1))
    print(f"-> {out / 'eval.json'}")


if __name__ == "__main__":
    main()
