"""The README's Python snippets run as written (from the repository root)."""

import os
import re

import numpy as np

from conftest import ROOT


def snippets():
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Python") : text.index("## Outputs")]
    return re.findall(r"```python\n(.*?)```", section, flags=re.S)


def test_the_readme_python_snippets_run(monkeypatch):
    blocks = snippets()
    assert len(blocks) == 3
    monkeypatch.chdir(ROOT)
    lib = {}
    exec(compile(blocks[0], "README.md (library)", "exec"), lib)
    sim = lib["sim"]
    assert sim.t == 3000.0 and 0 < sim.error_norm < 1
    env = {}
    exec(compile(blocks[1], "README.md (env)", "exec"), env)
    assert env["frame"].dtype == np.uint8 and env["frame"].shape[2] == 3
    assert all(env["truncations"].values()) and env["env"].sim.t == 100.0
    assert env["env"].state_space.contains(env["state"])
    vec = {}
    exec(compile(blocks[2], "README.md (vec env)", "exec"), vec)
    assert vec["obs"].shape[:2] == (16, 2) and vec["sb3_env"].num_envs == 32
