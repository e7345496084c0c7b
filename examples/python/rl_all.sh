#!/usr/bin/env bash
# The runs behind docs/rl.md, then the page (about 40 min of two cores here;
# each run prints its evaluation). From the repository root, with the package
# and torch + stable-baselines3 installed (see the README).
set -euo pipefail
py=${PYTHON:-python}
out=${OUT:-runs/rl}
t() { nice -n 10 "$py" examples/python/train_ppo.py "$@"; }
t --controller residual --timesteps 600000 --out "$out/residual"
t --controller none --timesteps 600000 --out "$out/none"
t --controller residual --defaults --reward-scale 1 --timesteps 200000 --out "$out/residual-sb3-defaults"
t --controller residual --effort-weight 1e-4 --timesteps 600000 --out "$out/residual-effort"
t --controller residual --effort-weight 1e-3 --timesteps 600000 --out "$out/residual-effort1e-3"
# What one setting changes, against the first (200k agent-steps, ~1.5 min each):
t --controller residual --timesteps 200000 --out "$out/ablation/1-rs100"
t --controller residual --timesteps 200000 --reward-scale 1 --out "$out/ablation/2-rs1"
t --controller residual --timesteps 200000 --defaults --out "$out/ablation/3-defaults-rs100"
nice -n 10 "$py" examples/python/rl_baselines.py --out "$out/baselines"   # ~20 s
"$py" examples/python/rl_report.py --runs "$out" --out docs/rl.md
