"""Shared fixtures: the repository, the covsim binary, scene paths."""

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCENES = ROOT / "scenes"


@pytest.fixture(scope="session")
def covsim_bin() -> Path:
    """The CLI built from this checkout (``COVSIM_BIN``, else target/release/covsim, built if missing)."""
    env = os.environ.get("COVSIM_BIN")
    if env:
        return Path(env)
    exe = ROOT / "target" / "release" / "covsim"
    if not exe.exists():
        subprocess.run(["cargo", "build", "--release", "--bin", "covsim"], cwd=ROOT, check=True)
    return exe


def run_cli(exe, *args, cwd=ROOT, check=True):
    """Run the covsim CLI; returns the CompletedProcess (text output)."""
    env = dict(os.environ, XDG_RUNTIME_DIR=os.environ.get("XDG_RUNTIME_DIR", "/tmp"))
    p = subprocess.run([str(exe), *map(str, args)], cwd=cwd, capture_output=True, text=True, env=env)
    if check and p.returncode != 0:
        raise AssertionError(f"covsim {' '.join(map(str, args))} exited {p.returncode}:\n{p.stderr}")
    return p


def need(module: str):
    """Import an RL library a test needs (torch, stable_baselines3, supersuit,
    torchrl): skipped, saying why, where it is not installed, unless
    ``COVSIM_REQUIRE_RL=1`` (set by .ci/run, which installs them)."""
    if os.environ.get("COVSIM_REQUIRE_RL") == "1":
        import importlib

        return importlib.import_module(module)
    return pytest.importorskip(module, reason=f"{module} is not installed (pip install torch stable-baselines3 supersuit torchrl)")
