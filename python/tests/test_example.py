"""examples/python/quickstart.py runs headless and draws its figure."""

import os
import subprocess
import sys

import numpy as np

from conftest import ROOT


def test_quickstart_runs_headless(tmp_path):
    out = tmp_path / "quickstart.png"
    env = dict(os.environ, MPLBACKEND="Agg")
    p = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "python" / "quickstart.py"), "--t-max", "100", "--out", str(out)],
        cwd=tmp_path,  # the example finds its scene from its own location
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr
    assert "stopped by t_max at t = 100.0 s" in p.stdout
    import matplotlib.image as mpimg

    img = mpimg.imread(out)
    assert img.shape[0] > 200 and img.shape[1] > 600
    assert len(np.unique(img.reshape(-1, img.shape[2]), axis=0)) > 50
