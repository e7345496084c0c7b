"""examples/python/train_ppo.py: its smoke run (a few hundred agent-steps of
PPO through CoverageVecEnv, then the evaluation) runs and writes what
examples/python/rl_report.py reads; the report is written from it."""

import json
import subprocess
import sys

from conftest import ROOT, need


def test_the_training_example_runs_and_the_report_is_written_from_it(tmp_path):
    need("torch")
    need("stable_baselines3")
    out = tmp_path / "runs" / "smoke"
    p = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "python" / "train_ppo.py"), "--smoke", "--out", str(out)],
        capture_output=True, text=True, timeout=600,
    )
    assert p.returncode == 0, p.stderr
    ev = json.loads((out / "eval.json").read_text())
    prog = json.loads((out / "progress.json").read_text())
    assert prog["meta"]["timesteps"] == 256 and prog["meta"]["controller"] == "residual"
    for who in ("trained", "random", "paper"):
        assert len(ev[who]["coverage"]) == 2
        assert all(0.0 < c < 1.0 for c in ev[who]["coverage"])
    # The same seeds for every policy: the paper's coverage is the paper's run.
    assert ev["trained"]["seeds"] == ev["paper"]["seeds"]
    md = tmp_path / "rl.md"
    p = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "python" / "rl_report.py"), "--runs", str(tmp_path / "runs"),
         "--out", str(md)],
        capture_output=True, text=True, timeout=300, env={"MPLBACKEND": "Agg", **__import__("os").environ},
    )
    assert p.returncode == 0, p.stderr
    text = md.read_text()
    assert "| smoke | trained | 2 |" in text and "Does anything beat" in text
    assert (tmp_path / "img" / "rl-curve.png").stat().st_size > 1000
