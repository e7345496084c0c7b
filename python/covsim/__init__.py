"""covsim: energy-aware 3-D dynamic coverage by teams of UAVs (Bentz & Panagou,
ICUAS 2017), simulated in Rust and driven from Python.

>>> import covsim
>>> sim = covsim.Simulation(covsim.Scene.from_file("scenes/quick.toml"))
>>> sim.run(t_max=20.0)
't_max'
>>> sim.field.shape, sim.error_norm < 1
((20, 40, 40), True)

``Scene`` and ``Simulation`` are the Rust library's objects; ``covsim.env``
holds the PettingZoo environment ``CoverageEnv``. Bad input raises
``InputError`` (a ``ValueError``) with covsim's exit-2 message,
``FILE: KEY: what is wrong``.
"""

from __future__ import annotations

import os as _os
import tempfile as _tempfile


def _ensure_runtime_dir() -> None:
    # Without XDG_RUNTIME_DIR the Vulkan/EGL loaders print a scary error line
    # when GPU adapters are probed; give the process a private one, as the
    # covsim binary does.
    d = _os.environ.get("XDG_RUNTIME_DIR")
    if d and _os.path.isdir(d):
        return
    try:
        path = _os.path.join(_tempfile.gettempdir(), f"covsim-runtime-{_os.getuid()}")
        _os.makedirs(path, mode=0o700, exist_ok=True)
        _os.chmod(path, 0o700)
        _os.environ["XDG_RUNTIME_DIR"] = path
    except (OSError, AttributeError):  # no getuid (Windows) or no temp dir
        pass


_ensure_runtime_dir()

from ._covsim import (  # noqa: E402
    MODES,
    GpuError,
    InputError,
    Scene,
    Simulation,
    SimulationError,
    __version__,
    plot,
    report_sweep,
    run_sweep as _run_sweep,
)


def members_table(out):
    """The per-member table of the sweep directory ``out`` (its
    ``members.csv``) as a dict of numpy arrays: numeric columns as float64
    (``nan`` for empty cells: a level not reached), ``config``,
    ``replicate`` and ``collisions`` as int64, other columns (varied keys
    whose values are not numbers) as str."""
    import csv

    import numpy as np

    path = _os.path.join(_os.fspath(out), "members.csv")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
        names = [] if not rows else list(rows[0].keys())
    table = {}
    for name in names:
        col = [r[name] for r in rows]
        try:
            vals = np.array([float(v) if v != "" else np.nan for v in col], dtype=np.float64)
        except ValueError:
            table[name] = np.array(col, dtype=str)
            continue
        if name in ("config", "replicate", "collisions", "obstacle_collisions") and not np.isnan(vals).any():
            vals = vals.astype(np.int64)
        table[name] = vals
    return table


def sweep_stats(out):
    """The statistics of the sweep directory ``out`` (its ``sweep.json``, as
    ``covsim collect`` writes it): per configuration n, missing, mean, sd,
    median and the bootstrap 95 % interval of t_90, t_99, t_999 and each
    agent's effort, and the pairwise t_90 differences."""
    import json

    with open(_os.path.join(_os.fspath(out), "sweep.json")) as f:
        return json.load(f)


def sweep(path, out, backend="cpu", jobs=None, gpu_batch=32, quiet=True, gpu_cohorts=1):
    """Run the sweep file ``path`` into the directory ``out``, exactly as
    ``covsim sweep PATH --out OUT --backend BACKEND [--jobs JOBS]
    [--gpu-batch GPU_BATCH] [--gpu-cohorts GPU_COHORTS]`` does
    (finished members are skipped, interrupted ones resumed), with the GIL
    released, and return the per-member table (:func:`members_table`).

    Bad input raises ``InputError`` (a ``ValueError``) naming the file and the
    key; members that failed raise ``SimulationError``.
    """
    code = _run_sweep(
        _os.fspath(path), _os.fspath(out), backend, jobs, gpu_batch, quiet, gpu_cohorts
    )
    if code == 130:
        raise KeyboardInterrupt("the sweep was interrupted; running members were checkpointed")
    if code != 0:
        raise SimulationError(
            f"{_os.fspath(out)}: some members failed (covsim sweep exit status {code})"
        )
    return members_table(out)

__all__ = [
    "MODES",
    "GpuError",
    "InputError",
    "Scene",
    "Simulation",
    "SimulationError",
    "__version__",
    "members_table",
    "plot",
    "report_sweep",
    "sweep",
    "sweep_stats",
]
