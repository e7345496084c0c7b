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
)

__all__ = [
    "MODES",
    "GpuError",
    "InputError",
    "Scene",
    "Simulation",
    "SimulationError",
    "__version__",
]
