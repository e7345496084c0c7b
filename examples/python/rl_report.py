"""Write docs/rl.md from the runs of examples/python/train_ppo.py: the
learning curves, then the evaluation of each trained policy next to random
actions and the paper's controller over the same held-out seeds, with
bootstrap confidence intervals and the paired difference to the paper.

    python examples/python/rl_report.py --runs runs/rl --out docs/rl.md

Every number in the page comes from the runs' ``progress.json`` and
``eval.json``; the page says which runs, their settings and wall times.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def ci(x, rng, n=10_000, level=0.95):
    """Mean and its percentile-bootstrap interval."""
    x = np.asarray(x, float)
    means = rng.choice(x, size=(n, len(x)), replace=True).mean(axis=1)
    lo, hi = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return x.mean(), lo, hi


def fmt(m, lo, hi, d=3):
    return f"{m:.{d}f} [{lo:.{d}f}, {hi:.{d}f}]"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", default=str(ROOT / "runs" / "rl"))
    ap.add_argument("--out", default=str(ROOT / "docs" / "rl.md"))
    ap.add_argument("--img", default=None, help="the learning-curve PNG (default: docs/img/rl-curve.png beside --out)")
    ap.add_argument("--note", action="append", default=[], help="a line of context for the page (repeatable)")
    args = ap.parse_args()
    out = Path(args.out)
    img = Path(args.img) if args.img else out.parent / "img" / "rl-curve.png"
    img.parent.mkdir(parents=True, exist_ok=True)
    runs = []
    for d in sorted(Path(args.runs).iterdir()):
        if (d / "progress.json").exists() and (d / "eval.json").exists():
            p = json.loads((d / "progress.json").read_text())
            e = json.loads((d / "eval.json").read_text())
            runs.append((d.name, p, e))
    if not runs:
        raise SystemExit(f"no runs with progress.json and eval.json under {args.runs}")
    rng = np.random.default_rng(0)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for name, p, e in runs:
        c = p["curve"]
        if c:
            ax.plot([r["timesteps"] for r in c], [r["episode_return"] for r in c], label=name)
    paper = np.mean(runs[0][2]["paper"]["coverage"])
    ax.axhline(paper, color="k", ls="--", lw=1, label="paper's controller (eval mean)")
    ax.set_xlabel("agent-steps of training")
    ax.set_ylabel("episode coverage 1 - E/E0 (training episodes)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(img, dpi=110)

    meta0 = runs[0][1]["meta"]
    lines = [
        "# Learning controllers: PPO through the batched environment",
        "",
        "Written by `examples/python/rl_report.py` from the runs of",
        "`examples/python/train_ppo.py` (do not edit by hand). Each run trains one",
        "policy shared by every UAV with stable-baselines3's PPO through",
        "`covsim.env.CoverageVecEnv(...).to_sb3()` (every agent of every simulation is",
        "a policy slot), then evaluates it with deterministic actions on held-out",
        "seeds, next to random actions on the same controller and the paper's",
        "controller on the same seeds (the same perturbed starts).",
        "",
        f"Scene `{Path(meta0['scene']).name}`; episodes of {meta0['max_steps']} steps "
        f"({meta0['max_steps'] * 0.1:.0f} s); score: the coverage `1 - E/E0` at the "
        "episode's end (1 is full coverage). Intervals are 95 % percentile-bootstrap "
        "intervals of the mean over the evaluation seeds; \"vs paper\" is the mean of the "
        "paired differences seed by seed.",
        "",
    ]
    lines += [n for n in args.note] + ([""] if args.note else [])
    lines += [
        "## Runs",
        "",
        "| run | controller | agent-steps | simulations × agents | reward scale | PPO | training wall time |",
        "|---|---|---:|---|---:|---|---:|",
    ]
    for name, p, e in runs:
        m = p["meta"]
        ppo = "SB3 defaults" if m["ppo"] == "defaults" else ", ".join(f"{k}={v}" for k, v in m["ppo"].items())
        lines.append(
            f"| {name} | {m['controller']} | {m['timesteps']:,} | {m['num_envs']} × 2 | "
            f"{m['reward_scale']:g} | {ppo} | {m['train_seconds'] / 60:.1f} min |"
        )
    lines += ["", "## Learning curves", "", f"![learning curves]({img.relative_to(out.parent).as_posix()})", ""]
    lines += [
        "Mean coverage of the training episodes finished in each rollout (the",
        "policy explores: these are stochastic actions).",
        "",
        "## Evaluation",
        "",
        "| run | policy | n | coverage at the end | vs paper (paired) | command chatter, m/s per step |",
        "|---|---|---:|---|---|---:|",
    ]
    verdicts = []
    for name, p, e in runs:
        pap = np.asarray(e["paper"]["coverage"])
        for who in ("trained", "random", "paper"):
            c = np.asarray(e[who]["coverage"])
            d = ci(c - pap, rng) if who != "paper" else None
            vs = fmt(*d) if d is not None else "—"
            lines.append(
                f"| {name} | {who} | {len(c)} | {fmt(*ci(c, rng))} | {vs} | {np.mean(e[who]['chatter']):.3f} |"
            )
            if who == "trained":
                m, lo, hi = d
                if lo > 0:
                    verdicts.append(f"- **{name}**: the trained policy beats the paper's controller "
                                    f"(+{m:.3f} coverage, interval [{lo:.3f}, {hi:.3f}] above 0).")
                elif hi < 0:
                    verdicts.append(f"- **{name}**: the trained policy is worse than the paper's controller "
                                    f"({m:.3f}, interval [{lo:.3f}, {hi:.3f}] below 0).")
                else:
                    verdicts.append(f"- **{name}**: no difference from the paper's controller can be told "
                                    f"({m:+.3f}, interval [{lo:.3f}, {hi:.3f}] includes 0).")
    lines += [
        "",
        "The chatter is the mean change of the linear command `(u, v, w)` from one",
        "step to the next, averaged over agents and steps: a policy that flips its",
        "command every step shows it here even when its coverage looks fine.",
        "",
        "## Does anything beat the paper's controller?",
        "",
        *verdicts,
        "",
        "The baseline controllers of issue 28 (lawnmower, random waypoints, global",
        "only, Lloyd) are not in covsim yet; this page gets their rows when",
        "`CoverageEnv`'s `controller=` accepts them.",
        "",
    ]
    out.write_text("\n".join(lines))
    print(f"wrote {out} and {img}")


if __name__ == "__main__":
    main()
