"""Type stubs of covsim's extension module (re-exported by ``covsim``)."""

from os import PathLike
from typing import Any, Dict, List, Mapping, Optional, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str
#: Mode names by code: ``("local", "global", "scan", "hold")``.
MODES: list[str]

class InputError(ValueError):
    """Bad input: the message is covsim's exit-2 message ``FILE: KEY: what is wrong``."""

    file: Optional[str]
    key: str
    msg: str

class GpuError(RuntimeError):
    """No usable GPU adapter, or the GPU failed."""

class SimulationError(RuntimeError):
    """The simulation cannot go on (a non-finite number, a misuse of the phases)."""

class Scene:
    """A validated scene and the TOML document it came from (immutable)."""

    @staticmethod
    def from_file(path: Union[str, PathLike[str]]) -> Scene:
        """Read and validate a scene file (raises ``InputError`` naming the key)."""
    @staticmethod
    def from_toml(text: str, origin: str = "<string>") -> Scene:
        """Parse and validate scene TOML text; ``origin`` names it in errors."""
    def with_overrides(self, overrides: Mapping[str, Any]) -> Scene:
        """A new scene with the dotted-key overrides of sweep files
        (``"planner.u_max"``, ``"agent_defaults.range"``, ``"agents.1.gamma"``:
        agents and elements number from 1, so ``agents.1`` is ``uav_0``).
        Validated again; ``InputError`` names the override's key."""
    def to_toml(self) -> str:
        """The scene's document as TOML text (comments dropped, numbers exact)."""
    def get(self, key: str) -> Any:
        """The value the document sets at a dotted key (numbers from 1), or ``None``."""
    def to_dict(self) -> Dict[str, Any]:
        """The resolved scene (defaults applied, angles in radians)."""
    @property
    def source(self) -> str: ...
    @property
    def n_agents(self) -> int: ...
    @property
    def dt(self) -> float: ...
    @property
    def t_max(self) -> float: ...
    @property
    def target(self) -> float: ...
    @property
    def seed(self) -> int: ...
    @property
    def voxel(self) -> float: ...
    @property
    def domain_min(self) -> Tuple[float, float, float]: ...
    @property
    def domain_max(self) -> Tuple[float, float, float]: ...
    @property
    def shape(self) -> Tuple[int, int, int]:
        """``(nz, ny, nx)`` of the field."""

class Simulation:
    """A scene on a field backend (``"cpu"``, ``"gpu"``, ``"auto"``), stepped
    from Python; on the CPU bit for bit ``covsim run``."""

    def __init__(
        self,
        scene: Union[Scene, str, PathLike[str]],
        backend: str = "cpu",
        record_every: float = 1.0,
    ) -> None: ...
    def step(self, n: int = 1) -> Optional[str]:
        """``n`` steps with the GIL released; the stop reason once stopped."""
    def run(self, t_max: Optional[float] = None) -> str:
        """Step to full coverage or the horizon (GIL released); the stop reason."""
    def decide(self) -> Optional[str]:
        """The decision phase alone at the current time; the stop reason or ``None``."""
    def advance(self) -> None:
        """The integration phase alone, after ``decide()``."""
    def override_commands(self, commands: npt.NDArray[np.float64]) -> None:
        """Between ``decide()`` and ``advance()``: ``(N, 6)`` body commands
        ``u v w q r s`` (rows starting with NaN are left alone), capped."""
    @property
    def scene(self) -> Scene: ...
    @property
    def t(self) -> float:
        """Simulated time, s."""
    @property
    def steps(self) -> int: ...
    @property
    def t_max(self) -> float:
        """The horizon, s (settable)."""
    @t_max.setter
    def t_max(self, value: float) -> None: ...
    @property
    def error_norm(self) -> float:
        """``E/E0`` at the last decision."""
    @property
    def e0(self) -> float: ...
    @property
    def error(self) -> float: ...
    @property
    def stop_reason(self) -> Optional[str]: ...
    @property
    def decided(self) -> bool: ...
    @property
    def backend(self) -> str: ...
    @property
    def adapter(self) -> str: ...
    @property
    def n_agents(self) -> int: ...
    @property
    def field(self) -> npt.NDArray[np.float32]:
        """A read-only copy of ``Q``, float32 ``(nz, ny, nx)``."""
    @property
    def solid(self) -> npt.NDArray[np.bool_]:
        """Solid voxels, read-only bool ``(nz, ny, nx)`` (all False without obstacles)."""
    @property
    def region(self) -> npt.NDArray[np.bool_]:
        """The region of interest's free voxels, read-only bool ``(nz, ny, nx)``."""
    @property
    def agents(self) -> Dict[str, npt.NDArray[Any]]:
        """``position``, ``attitude`` ``(N, 3)``; ``mode`` (uint8 codes into
        ``MODES``), ``effort``, ``weighted_effort``, ``e_hat`` ``(N,)``;
        ``command`` ``(N, 6)``; ``waypoint`` ``(N, 3)``."""
    def rotations(self) -> npt.NDArray[np.float64]:
        """``(N, 3, 3)`` body-to-world rotations ``R1(Ω)``."""
    def local_terms(self) -> npt.NDArray[np.float64]:
        """``(N, 7)``: ``ê, a0 … a5`` at the last decision."""
    def summary(self) -> Dict[str, Any]:
        """The dict of ``summary.json`` so far (``stop_reason`` ``None`` while running)."""
    def metrics(self) -> Dict[str, npt.NDArray[Any]]:
        """The rows of ``metrics.csv`` as columns: ``t``, ``error_norm``,
        ``min_separation_margin`` ``(rows,)``; ``mode``, ``effort`` ``(rows, N)``."""
    def patches(self, k: int = 5, extent: Optional[float] = None) -> npt.NDArray[np.float32]:
        """``(N, k, k, k)`` samples of ``min(Q, C*)/C*`` in each body frame."""
    def render_slice(
        self,
        axis: str = "z",
        at: Optional[float] = None,
        width: int = 800,
        height: int = 600,
        vmax: Optional[float] = None,
    ) -> npt.NDArray[np.uint8]:
        """The slice render of ``covsim render`` as RGB ``(height, width, 3)``."""

def run_sweep(
    path: str,
    out: str,
    backend: str = "cpu",
    jobs: Optional[int] = None,
    gpu_batch: int = 32,
    quiet: bool = True,
    gpu_cohorts: int = 1,
) -> int:
    """Run a sweep file into ``out`` as ``covsim sweep`` does (GIL released);
    returns its exit status (0 done, 1 members failed, 130 interrupted).
    Bad input raises ``InputError``. Use ``covsim.sweep`` for the table."""
    ...

def plot(dir: str, out: Optional[str] = None) -> List[str]:
    """The figures of a run or sweep directory, as ``covsim plot DIR``
    (default into ``dir/plots``); returns the files written."""
    ...

def report_sweep(dir: str, out: str) -> str:
    """The ensemble report of a sweep directory, as ``covsim report --sweep
    DIR --out OUT`` (figures in ``OUT``'s folder ``img/ensembles/``);
    returns the report's path."""
    ...

CONTROLLERS: list[str]

class EnvCore:
    """``B`` sub-environments of one scene stepped together in Rust (behind
    ``covsim.env.CoverageEnv`` and ``CoverageVecEnv``; use those)."""

    def __init__(
        self,
        scene: Union[Scene, str, PathLike[str]],
        num_envs: int,
        controller: str = "none",
        backend: str = "cpu",
        t_max: Optional[float] = None,
        max_steps: Optional[int] = None,
        patch: int = 5,
        max_neighbours: Optional[int] = None,
        effort_weight: float = 0.0,
        reward_scale: float = 1.0,
        position_sigma: float = 1.0,
        yaw_sigma_deg: float = 10.0,
        auto_reset: bool = True,
    ) -> None: ...
    def reset(self, seed: Optional[int] = None, perturb: bool = True) -> np.ndarray: ...
    def step(
        self, actions: np.ndarray
    ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Optional[np.ndarray], Dict[str, np.ndarray]]: ...
    def state(self) -> np.ndarray: ...
    @property
    def sims(self) -> List[Optional[Simulation]]: ...
    @property
    def seeds(self) -> List[Tuple[int, int]]: ...
    @property
    def done(self) -> List[bool]: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def n_agents(self) -> int: ...
    @property
    def max_steps(self) -> int: ...
    @property
    def t_max(self) -> float: ...
    @property
    def controller(self) -> str: ...
    @property
    def backend(self) -> str: ...
    @property
    def gpu_submissions(self) -> Optional[int]: ...
    @property
    def neighbours(self) -> int: ...
    @property
    def obs_parts(self) -> List[Tuple[str, int, int]]: ...
    @property
    def obs_bounds(self) -> Tuple[np.ndarray, np.ndarray]: ...
    @property
    def state_parts(self) -> List[Tuple[str, int, int]]: ...
    @property
    def state_bounds(self) -> Tuple[np.ndarray, np.ndarray]: ...
    @property
    def term_scales(self) -> np.ndarray: ...
