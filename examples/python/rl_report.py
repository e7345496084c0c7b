"""Write docs/rl.md from the runs of examples/python/train_ppo.py: the
learning curves, then the evaluation of each trained policy next to random
actions and the paper's controller over the same held-out seeds, with
bootstrap confidence intervals and the paired difference to the paper.

    python examples/python/rl_report.py --runs runs/rl --out docs/rl.md
    python examples/python/rl_report.py --runs runs/rl --out docs/rl.md --sections-only

With ``runs/rl/baselines/eval.json`` (``examples/python/rl_baselines.py``)
the page gets the scene controllers' rows (the paper's and the baselines)
on the same seeds, and with runs under ``runs/rl/ablation/`` (train_ppo.py
runs that differ in one setting) a table of what that setting changed;
``--sections-only`` rewrites those two sections alone in an existing page
(between their markers), from those files.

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


def what_mattered(runs, rng):
    """Lines comparing the runs that differ in their settings, from their numbers."""
    by = {n: (p, e) for n, p, e in runs}
    out = []
    if "residual-sb3-defaults" in by and "residual" in by:
        (pd, ed), (pt, et) = by["residual-sb3-defaults"], by["residual"]
        ts = pd["curve"][-1]["timesteps"]
        rd = pd["curve"][-1]["episode_return"]
        rt = float(np.interp(ts, [c["timesteps"] for c in pt["curve"]], [c["episode_return"] for c in pt["curve"]]))
        kw = ", ".join(f"{k}={v}" for k, v in pt["meta"]["ppo"].items()) if pt["meta"]["ppo"] != "defaults" else "defaults"
        out += [
            "## What mattered",
            "",
            f"- **PPO's defaults learn slowly here.** With stable-baselines3's defaults and the rewards "
            f"unscaled (a step's team reward is 1e-5 to 1e-3), {ts:,} agent-steps reached a training return "
            f"of {rd:.2f} (deterministic evaluation {fmt(*ci(ed['trained']['coverage'], rng))}, "
            f"random actions {np.mean(ed['random']['coverage']):.3f}); with the rewards × "
            f"{pt['meta']['reward_scale']:g} and {kw}, the same budget reached {rt:.2f}. The two runs change "
            "several settings at once (the reward scale, the rollout length and so the number of updates, "
            "the batch, the epochs, γ), so they do not say which one mattered most.",
        ]
        eff = sorted((p["meta"].get("effort_weight", 0.0), n) for n, (p, e) in by.items()
                     if n.startswith("residual") and n != "residual-sb3-defaults")
        if len(eff) > 1:
            parts = []
            for w, n in eff:
                e = by[n][1]["trained"]
                parts.append(f"{w:g}: coverage {np.mean(e['coverage']):.3f}, effort {np.mean(e.get('effort', [np.nan])):.0f}, "
                             f"chatter {np.mean(e['chatter']):.2f} m/s")
            out += [
                "- **An effort penalty** (`effort_weight`, per unit of `∫ |u|+…|s| dt`) against the same "
                "residual runs: " + "; ".join(parts) + ".",
            ]
        out += [""]
    return out


BEGIN, END = "<!-- baselines: begin -->", "<!-- baselines: end -->"
OLD_NOTE = "The baseline controllers of issue 28"


ABL_BEGIN, ABL_END = "<!-- ablation: begin -->", "<!-- ablation: end -->"


def ablation_section(root, rng):
    """Runs under ``root`` that differ in one setting, marked: their settings,
    training return and evaluation, and the paired differences between them."""
    runs = []
    for d in sorted(Path(root).iterdir()):
        if (d / "progress.json").exists() and (d / "eval.json").exists():
            runs.append((d.name, json.loads((d / "progress.json").read_text()),
                         json.loads((d / "eval.json").read_text())))
    if not runs:
        return []
    keys = ["controller", "timesteps", "num_envs", "max_steps", "reward_scale", "effort_weight", "ppo", "seed"]

    def val(p, k):
        v = p["meta"].get(k)
        if k == "ppo":
            return "SB3 defaults" if v == "defaults" else ", ".join(f"{a}={b}" for a, b in v.items())
        return f"{v:,}" if isinstance(v, int) and not isinstance(v, bool) else str(v)

    differ = [k for k in keys if len({val(p, k) for _, p, _ in runs}) > 1]
    same = "; ".join(f"{k}: {val(runs[0][1], k)}" for k in keys if k not in differ)
    lines = [
        ABL_BEGIN,
        "### Settings changed one at a time",
        "",
        f"Runs of `train_ppo.py` that differ only in {', '.join(differ) or 'nothing'} ({same}), "
        "evaluated on the same held-out seeds:",
        "",
        "| run | " + " | ".join(differ) + " | training return at the end | coverage at the end | vs paper (paired) | training wall time |",
        "|---|" + "---:|" * len(differ) + "---:|---|---|---:|",
    ]
    for name, p, e in runs:
        pap = np.asarray(e["paper"]["coverage"])
        c = np.asarray(e["trained"]["coverage"])
        ret = p["curve"][-1]["episode_return"] if p["curve"] else float("nan")
        lines.append(f"| {name} | " + " | ".join(val(p, k) for k in differ)
                     + f" | {ret:.2f} | {fmt(*ci(c, rng))} | {fmt(*ci(c - pap, rng))} | "
                     f"{p['meta']['train_seconds'] / 60:.1f} min |")
    (n0, _, e0), pairs = runs[0], []
    for n1, _, e1 in runs[1:]:
        d = ci(np.asarray(e1["trained"]["coverage"]) - np.asarray(e0["trained"]["coverage"]), rng)
        word = ("better" if d[1] > 0 else "worse" if d[2] < 0 else "not distinguishable")
        pairs.append(f"{n1} {fmt(*d)} ({word})")
    if pairs:
        lines += ["", f"Against {n0}, seed by seed (coverage): " + "; ".join(pairs) + ". "
                  "One training seed each: the intervals are over evaluation seeds, not over training runs."]
    lines += [ABL_END, ""]
    return lines


def replace_marked(text, begin, end, section, before=None):
    """``text`` (lines) with the lines from ``begin`` to ``end`` replaced by
    ``section``, or ``section`` put before the line ``before`` (or at the end)."""
    if begin in text:
        i, j = text.index(begin), text.index(end)
        return text[:i] + section + text[j + 2:]
    k = text.index(before) if before in text else len(text)
    return text[:k] + section + text[k:]


def baselines_section(path, rng):
    """The scene controllers' evaluation (``rl_baselines.py``'s eval.json), marked."""
    d = json.loads(Path(path).read_text())
    ev, meta = d["eval"], d["meta"]
    pap = np.asarray(ev["paper"]["coverage"])
    lines = [
        BEGIN,
        "## The scene controllers on the same seeds",
        "",
        "The paper's controller and the baselines of [docs/baselines.md](baselines.md)",
        f"(`controller=` of the environments, `[controller] kind` of a scene), over the same "
        f"{len(meta['seeds'])} held-out seeds and {meta['max_steps']}-step episodes as the trained "
        "policies above (the same perturbed starts: the paper's row is the one above), written by "
        "`examples/python/rl_baselines.py` "
        f"({sum(meta['wall_seconds'].values()):.0f} s in all, load average {meta['load']:.1f}).",
        "",
        "| controller | n | coverage at the end | vs paper (paired) | command chatter, m/s per step | effort per agent |",
        "|---|---:|---|---|---:|---:|",
    ]
    verdicts, better = [], []
    for kind, e in ev.items():
        c = np.asarray(e["coverage"])
        d = ci(c - pap, rng) if kind != "paper" else None
        lines.append(
            f"| {kind} | {len(c)} | {fmt(*ci(c, rng))} | {fmt(*d) if d else '—'} | "
            f"{np.mean(e['chatter']):.3f} | {np.mean(e['effort']):.0f} |"
        )
        if d:
            m, lo, hi = d
            word = ("beats" if lo > 0 else "is worse than" if hi < 0 else "cannot be told from")
            verdicts.append(f"{kind} {word} it ({m:+.3f}, [{lo:.3f}, {hi:.3f}])")
            if lo > 0:
                better.append(kind)
    lines += [
        "",
        "Against the paper's controller at this horizon: " + "; ".join(verdicts) + ". "
        + (f"{', '.join(better)} beat{'s' if len(better) == 1 else ''} it." if better
           else "No baseline beats it."),
        END,
        "",
    ]
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", default=str(ROOT / "runs" / "rl"))
    ap.add_argument("--out", default=str(ROOT / "docs" / "rl.md"))
    ap.add_argument("--img", default=None, help="the learning-curve PNG (default: docs/img/rl-curve.png beside --out)")
    ap.add_argument("--note", action="append", default=[], help="a line of context for the page (repeatable)")
    ap.add_argument("--sections-only", action="store_true",
                    help="rewrite only the scene controllers' and the ablation sections of an existing --out")
    args = ap.parse_args()
    out = Path(args.out)
    base = Path(args.runs) / "baselines" / "eval.json"
    abl = Path(args.runs) / "ablation"
    if args.sections_only:
        text = out.read_text().split("\n")
        rng = np.random.default_rng(0)
        if base.exists():
            section = baselines_section(base, rng)
            if BEGIN in text or not any(line.startswith(OLD_NOTE) for line in text):
                text = replace_marked(text, BEGIN, END, section)
            else:  # the page from before the baselines: its note goes
                i = next(k for k, line in enumerate(text) if line.startswith(OLD_NOTE))
                j = next(k for k in range(i, len(text)) if not text[k].strip())
                text[i:j + 1] = section
        if abl.is_dir():
            text = replace_marked(text, ABL_BEGIN, ABL_END, ablation_section(abl, rng),
                                  before="## Does anything beat the paper's controller?")
        out.write_text("\n".join(text))
        print(f"wrote the scene controllers' and ablation sections of {out}")
        return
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
    ax.set_ylabel("training return / reward scale")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(img, dpi=110)

    # Behaviour: the first evaluation seed's tracks, trained against the paper.
    tracked = [(n, e) for n, p, e in runs if "track" in e["trained"]]
    track_img = img.with_name("rl-tracks.png")
    if tracked:
        fig, axes = plt.subplots(1, len(tracked) + 1, figsize=(3.2 * (len(tracked) + 1), 3.4), sharey=True)
        panels = [("paper's controller", tracked[0][1]["paper"]["track"])]
        panels += [(f"{n} (trained)", e["trained"]["track"]) for n, e in tracked]
        try:
            import covsim

            sc = covsim.Scene.from_file(runs[0][1]["meta"]["scene"])
            box = (sc.domain_min, sc.domain_max)
        except Exception:  # the scene moved: the tracks' own extent
            box = None
        for ax, (title, tr) in zip(np.atleast_1d(axes), panels):
            if box:
                ax.set_xlim(box[0][0], box[1][0])
                ax.set_ylim(box[0][1], box[1][1])
            t = np.asarray(tr)
            for i in range(t.shape[1]):
                ax.plot(t[:, i, 0], t[:, i, 1], lw=0.8)
                ax.plot(t[0, i, 0], t[0, i, 1], "ko", ms=3)
            ax.set_title(title, fontsize=8)
            ax.set_aspect("equal")
            ax.set_xlabel("x, m")
        np.atleast_1d(axes)[0].set_ylabel("y, m")
        fig.tight_layout()
        fig.savefig(track_img, dpi=110)
        speeds = ", ".join(
            f"{title} {np.linalg.norm(np.diff(np.asarray(tr), axis=0), axis=2).mean() / 0.1:.1f} m/s"
            for title, tr in panels
        )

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
        "paired differences seed by seed. The policies are trained and judged on the coverage after "
        f"{meta0['max_steps'] * 0.1:.0f} s only; the paper's controller is built for the whole mission "
        "(energy-aware, to full coverage), not for this horizon.",
        "",
    ]
    lines += [n for n in args.note] + ([""] if args.note else [])
    lines += [
        "## Runs",
        "",
        "| run | controller | agent-steps | simulations × agents | reward scale | effort weight | PPO | training wall time |",
        "|---|---|---:|---|---:|---:|---|---:|",
    ]
    for name, p, e in runs:
        m = p["meta"]
        ppo = "SB3 defaults" if m["ppo"] == "defaults" else ", ".join(f"{k}={v}" for k, v in m["ppo"].items())
        lines.append(
            f"| {name} | {m['controller']} | {m['timesteps']:,} | {m['num_envs']} × 2 | "
            f"{m['reward_scale']:g} | {m.get('effort_weight', 0.0):g} | {ppo} | {m['train_seconds'] / 60:.1f} min |"
        )
    lines += ["", "## Learning curves", "", f"![learning curves]({img.relative_to(out.parent).as_posix()})", ""]
    lines += [
        "Mean return of the training episodes finished in each rollout over the",
        "reward scale: the coverage `1 - E/E0` they reached, less the effort",
        "weight times the agent's effort (the policy explores: stochastic actions).",
        "",
        "## Evaluation",
        "",
        "| run | policy | n | coverage at the end | vs paper (paired) | command chatter, m/s per step | effort per agent |",
        "|---|---|---:|---|---|---:|---:|",
    ]
    verdicts = []
    for name, p, e in runs:
        pap = np.asarray(e["paper"]["coverage"])
        for who in ("trained", "random", "paper"):
            c = np.asarray(e[who]["coverage"])
            d = ci(c - pap, rng) if who != "paper" else None
            vs = fmt(*d) if d is not None else "—"
            lines.append(
                f"| {name} | {who} | {len(c)} | {fmt(*ci(c, rng))} | {vs} | {np.mean(e[who]['chatter']):.3f} | "
                f"{np.mean(e[who].get('effort', [np.nan])):.0f} |"
            )
            if who == "trained":
                m, lo, hi = d
                chat = np.mean(e["trained"]["chatter"]) / max(np.mean(e["paper"]["chatter"]), 1e-12)
                eff = (np.mean(e["trained"].get("effort", [np.nan]))
                       / max(np.mean(e["paper"].get("effort", [np.nan])), 1e-12))
                cost = f" It chatters {chat:.1f}× as much as the paper's controller and spends {eff:.1f}× its effort."
                if lo > 0:
                    verdicts.append(f"- **{name}**: the trained policy beats the paper's controller "
                                    f"(+{m:.3f} coverage, interval [{lo:.3f}, {hi:.3f}] above 0)." + cost)
                elif hi < 0:
                    verdicts.append(f"- **{name}**: the trained policy is worse than the paper's controller "
                                    f"({m:.3f}, interval [{lo:.3f}, {hi:.3f}] below 0)." + cost)
                else:
                    verdicts.append(f"- **{name}**: no difference from the paper's controller can be told "
                                    f"({m:+.3f}, interval [{lo:.3f}, {hi:.3f}] includes 0)." + cost)
    lines += [
        "",
        "The chatter is the mean change of the linear command `(u, v, w)` from one",
        "step to the next, averaged over agents and steps: a policy that flips its",
        "command every step shows it here even when its coverage looks fine. The",
        "effort is `∫ |u|+|v|+|w|+|r|+|s| dt` over the episode, per agent.",
        "",
        *(["## Behaviour", "",
            f"![tracks]({track_img.relative_to(out.parent).as_posix()})", "",
            "The x-y tracks of both agents over the first evaluation seed's episode",
            "(dots: the starts), the paper's controller and each trained policy; the",
            f"agents' mean speeds over it: {speeds} (`max_speed` 10 m/s).", ""]
          if tracked else []),
        *what_mattered(runs, rng),
        *(ablation_section(abl, rng) if abl.is_dir() else []),
        "## Does anything beat the paper's controller?",
        "",
        *verdicts,
        "",
        *(baselines_section(base, rng) if base.exists() else
          ["The scene controllers' rows come from `examples/python/rl_baselines.py` "
           "(none under --runs).", ""]),
    ]
    out.write_text("\n".join(lines))
    print(f"wrote {out} and {img}")


if __name__ == "__main__":
    main()
