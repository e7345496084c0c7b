"""Reinforcement-learning environments of covsim: each UAV is an agent.

- ``CoverageEnv``: a PettingZoo ``ParallelEnv`` of one simulation.
- ``CoverageVecEnv``: ``num_envs`` simulations stepped together in Rust on
  every core with the GIL released (VMAS's design): stacked numpy arrays
  ``(B, N, …)`` in and out, automatic reset per sub-environment, and
  adapters for stable-baselines3 (``.to_sb3()``, one policy slot per agent)
  and TorchRL (``covsim.torchrl.CoverageTorchEnv``).

Both run the same Rust code (``covsim._covsim.EnvCore``, which calls the
library's ``covsim::env``): sub-environment ``b`` of a ``CoverageVecEnv``
seeded ``s`` is a ``CoverageEnv`` reset with seed ``s + b``, bit for bit on
the CPU, episode after episode.

``CoverageEnv(scene, controller="none", backend="cpu", t_max=None,
patch=5, effort_weight=0.0, render_mode=None, *, max_steps=None,
reward_scale=1.0, position_sigma=1.0, yaw_sigma_deg=10.0,
max_neighbours=None)``. ``scene`` is a path or a ``covsim.Scene``.

Agents ``uav_0 … uav_{N-1}`` (in scene order).

**Controllers** (``CONTROLLERS``): ``"none"``: the action is the command
(the hybrid automaton still runs: its modes and waypoints are observed, its
commands replaced); ``"paper"``: the paper's automaton flies and actions are
ignored; ``"residual"``: the scaled action is added to the paper's command;
``"lawnmower"``, ``"random"``, ``"global_only"``, ``"lloyd"``: that baseline
(the scene key ``controller.kind``, docs/model.md §14, its settings from the
scene's ``[controller.*]`` tables) flies and actions are ignored. With
``"none"`` and ``"residual"`` the scene's own ``controller.kind`` runs.

**Actions** ``Box(-1, 1, (5,), float32)``: ``(u, v, w, r, s)`` clipped to
``[-1, 1]`` and scaled to the agent's caps: ``u, v, w`` times ``max_speed``
(the speed is then capped to ``max_speed``, direction kept) and the body
rates ``r, s`` times ``max_rate``. The roll rate ``q`` is not an action (0
with ``"none"``, the paper's with ``"residual"``). ``step`` takes a dict
with an action for every live agent (with ``"paper"`` or a baseline it may be empty): a
missing agent, an unknown key, an array in place of the dict, an action of
another shape and a NaN or infinite number raise ``ValueError`` before
anything is stepped.

**Observation** (a flat ``Box`` of float32 with true, finite bounds;
``env.obs_slices`` names the parts), per agent:

- ``position``: ``(p - D.min) / (D.max - D.min)``, in ``[0, 1]``;
- ``attitude``: ``sin, cos`` of ``Φ``, ``Θ``, ``Ψ``, in ``[-1, 1]``;
- ``mode``: one-hot over ``covsim.MODES`` (local, global, scan, hold);
- ``terms``: ``tanh(x / scale)`` of ``ê, a0 … a5`` (eq. 12, 15–21), in
  ``(-1, 1)``: the scales (``env.term_scales``) are ``|ê|`` and ``|a0|`` of
  the agent alone in an uncovered field, its whole sector inside, and
  ``|ê|/R`` for ``a1..a3`` (per metre), ``|ê|`` for ``a4, a5`` (per
  radian); then ``|ê|/scale ≤ 1`` up to the voxels' sampling of the sector
  (``ê`` is negative: ``tanh(-1) = -0.76`` at the start);
- ``time``: the share of the episode's steps left, in ``[0, 1]``;
- ``neighbours``: for the ``max_neighbours`` nearest others (default all),
  nearest first, the relative position in the agent's body frame divided by
  its range ``R`` (bounded by the domain's diagonal over ``R``) and a flag
  that is 1 within ``R``;
- ``patch``: ``patch³`` samples of ``min(Q, C*)/C*`` on a cube of half-side
  ``R`` around the agent, in its body frame (``Simulation.patches``); 1
  outside the domain. Among obstacles (a scene with ``[[obstacles]]`` or a
  ``[coverage] region``) the patch has two channels, one after the other
  (``covsim::env::PATCH_CHANNELS_CLUTTER``): ``coverage``, which reads 1
  wherever there is nothing to cover (outside the domain, solid voxels,
  voxels outside the region or uncoverable, as ``E`` counts them), then
  ``solid``, 1 on a solid voxel or outside the domain and 0 elsewhere; both
  in ``[0, 1]``, so the observation space's bounds hold. Its length is then
  ``2 patch³`` (``env.observation_space``).

**State** (``env.state()``, ``env.state_space``; centralised critics):
every agent's ``position``, ``attitude``, ``mode`` and ``terms``, then
``time``, then the covered share ``∫ min(Q, C*) / (C* |D_j|)`` of every
subdomain ``D_j``, all in ``[0, 1]`` or ``[-1, 1]``.

**Reward**: ``reward_scale`` times the team's ``-ΔE/E0`` over the step (the
same for every agent; an episode's rewards add up to ``reward_scale (1 -
E/E0)``), minus ``effort_weight`` times the agent's effort over the step
(``∫ |u|+|v|+|w|+|r|+|s| dt``).

**Episodes** terminate at full coverage (``E/E0 ≤ time.stop_error``:
``terminations``) and are truncated after ``max_steps`` steps or ``t_max``
seconds (default the scene's ``time.t_max``: ``truncations``). ``infos``
of every agent: ``t``, ``error_norm``, and ``mode`` as an integer code into
``covsim.MODES``. Stepping an ended episode raises ``ValueError``.

``reset(seed=…)`` perturbs the start poses as a sweep's ``[perturb]``
does (``covsim::sweep::perturb``): each position by a normal offset of
``position_sigma`` metres per axis, each yaw by ``yaw_sigma_deg`` degrees,
redrawn until inside the domain and clear of the agents placed before
(``r_i + r_j``). Episode ``e`` after ``reset(seed=s)`` draws replicate
``e + 1`` of seed ``s``; ``reset()`` without a seed goes on to the next
episode. ``reset(options={"perturb": False})`` starts from the scene's own
poses. ``render()`` returns the slice render of ``Q`` at the agents' mean
height as an RGB array.

Environments pickle (their simulations with them) and step in a process
forked after covsim has stepped.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Dict, List, Optional, Tuple, Union

import numpy as np

try:
    from gymnasium import spaces
    from pettingzoo import ParallelEnv
except ImportError as e:  # pragma: no cover - the message is the point
    raise ImportError(
        "covsim.env needs pettingzoo and gymnasium: pip install 'covsim[env]'"
    ) from e

from . import MODES, Scene, Simulation
from ._covsim import CONTROLLERS, EnvCore

__all__ = ["CONTROLLERS", "CoverageEnv", "CoverageVecEnv"]

#: Numbers in one action.
ACTION_LEN = 5


def _box(bounds) -> spaces.Box:
    low, high = bounds
    return spaces.Box(low=np.asarray(low, np.float32), high=np.asarray(high, np.float32), dtype=np.float32)


def _slices(parts) -> Dict[str, slice]:
    out: Dict[str, slice] = {}
    for name, start, length in parts:
        out.setdefault(name, slice(start, start + length))
    return out


def _core(scene, num_envs, controller, backend, t_max, max_steps, patch, max_neighbours,
          effort_weight, reward_scale, position_sigma, yaw_sigma_deg, auto_reset) -> EnvCore:
    """The Rust core, with the arguments checked as Python sees them."""
    for name, v in (("patch", patch), ("num_envs", num_envs), ("max_steps", max_steps),
                    ("max_neighbours", max_neighbours)):
        if v is not None and not isinstance(v, (int, np.integer)) or isinstance(v, bool):
            raise ValueError(f"{name}: expected an integer, got {v!r}")
    if not isinstance(controller, str):
        raise ValueError(f"controller: expected one of {', '.join(CONTROLLERS)}, got {controller!r}")
    return EnvCore(
        scene, int(num_envs), controller, backend,
        None if t_max is None else float(t_max),
        None if max_steps is None else int(max_steps),
        int(patch),
        None if max_neighbours is None else int(max_neighbours),
        float(effort_weight), float(reward_scale), float(position_sigma), float(yaw_sigma_deg),
        auto_reset,
    )


class _Spaces:
    """What both environments derive from their core."""

    _core: EnvCore

    def _init_spaces(self) -> None:
        core = self._core
        self.obs_slices: Dict[str, slice] = _slices(core.obs_parts)
        self.state_slices: Dict[str, slice] = _slices(core.state_parts)
        self.single_observation_space = _box(core.obs_bounds)
        self.single_action_space = spaces.Box(low=-1.0, high=1.0, shape=(ACTION_LEN,), dtype=np.float32)
        self.state_space = _box(core.state_bounds)
        #: ``(N, 7)``: the divisors of ``ê, a0 … a5`` in the observation.
        self.term_scales = core.term_scales

    @property
    def controller(self) -> str:
        return self._core.controller

    @property
    def backend(self) -> str:
        return self._core.backend

    @property
    def max_steps(self) -> int:
        """Steps per episode."""
        return self._core.max_steps

    @property
    def t_max(self) -> float:
        """Seconds per episode."""
        return self._core.t_max

    @property
    def max_neighbours(self) -> int:
        return self._core.neighbours


class CoverageEnv(_Spaces, ParallelEnv):
    """Energy-aware 3-D dynamic coverage as a PettingZoo ``ParallelEnv``
    (see the module's documentation for spaces, reward and episodes)."""

    metadata = {
        "render_modes": ["rgb_array"],
        "name": "covsim_coverage_v1",
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scene: Union[str, "Scene", Any],
        controller: str = "none",
        backend: str = "cpu",
        t_max: Optional[float] = None,
        patch: int = 5,
        effort_weight: float = 0.0,
        render_mode: Optional[str] = None,
        *,
        max_steps: Optional[int] = None,
        reward_scale: float = 1.0,
        position_sigma: float = 1.0,
        yaw_sigma_deg: float = 10.0,
        max_neighbours: Optional[int] = None,
    ) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: expected None or 'rgb_array', got {render_mode!r}")
        self.base_scene: Scene = scene if isinstance(scene, Scene) else Scene.from_file(scene)
        self._core = _core(self.base_scene, 1, controller, backend, t_max, max_steps, patch,
                           max_neighbours, effort_weight, reward_scale, position_sigma,
                           yaw_sigma_deg, False)
        self.render_mode = render_mode
        self.effort_weight = float(effort_weight)
        self.reward_scale = float(reward_scale)
        self.patch = int(patch)
        self._init_spaces()
        n = self.base_scene.n_agents
        self.possible_agents: List[str] = [f"uav_{i}" for i in range(n)]
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self.agents: List[str] = []
        self._obs_spaces = {a: self.single_observation_space for a in self.possible_agents}
        self._act_spaces = {
            a: spaces.Box(low=-1.0, high=1.0, shape=(ACTION_LEN,), dtype=np.float32)
            for a in self.possible_agents
        }
        #: ``(N, 6)``: the body commands ``u v w q r s`` applied over the last step.
        self.last_commands = np.zeros((n, 6))

    # -- spaces ---------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Box:
        """The same ``Box`` object for every call (PettingZoo's API test checks it)."""
        return self._obs_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        """The same ``Box`` object for every call, one per agent (seeded apart)."""
        return self._act_spaces[agent]

    @property
    def sim(self) -> Optional[Simulation]:
        """The episode's ``covsim.Simulation`` (``None`` before ``reset``)."""
        return self._core.sims[0]

    # -- episodes -------------------------------------------------------
    def reset(
        self, seed: Optional[int] = None, options: Optional[dict] = None
    ) -> Tuple[Dict[str, np.ndarray], Dict[str, dict]]:
        perturb = True if options is None else bool(options.get("perturb", True))
        if seed is not None and not isinstance(seed, (int, np.integer)):
            raise ValueError(f"seed: expected an integer, got {seed!r}")
        obs = self._core.reset(None if seed is None else int(seed) % 2**64, perturb)[0]
        self.agents = self.possible_agents[:]
        self.last_commands = np.zeros((len(self.possible_agents), 6))
        sim = self.sim
        modes = sim.agents["mode"]
        return self._obs_dict(obs), self._infos(sim.t, sim.error_norm, modes)

    def step(
        self, actions: Dict[str, Any]
    ) -> Tuple[
        Dict[str, np.ndarray],
        Dict[str, float],
        Dict[str, bool],
        Dict[str, bool],
        Dict[str, dict],
    ]:
        if self.sim is None:
            raise RuntimeError("step() before reset()")
        if not self.agents:
            raise ValueError("step: the episode has ended (see terminations and truncations); call reset() first")
        act = self._action_array(actions)
        obs, rew, term, trunc, _final, info = self._core.step(act[None])
        self.last_commands = info["command"][0]
        done_full, done_time = bool(term[0]), bool(trunc[0])
        r = rew[0]
        rewards = {a: float(r[i]) for i, a in enumerate(self.possible_agents)}
        terms = {a: done_full for a in self.possible_agents}
        truncs = {a: done_time for a in self.possible_agents}
        infos = self._infos(float(info["t"][0]), float(info["error_norm"][0]), info["mode"][0])
        if done_full or done_time:
            self.agents = []
        return self._obs_dict(obs[0]), rewards, terms, truncs, infos

    def state(self) -> np.ndarray:
        """The global state (see the module's documentation), float32."""
        if self.sim is None:
            raise RuntimeError("state() before reset()")
        return self._core.state()[0]

    def render(self) -> Optional[np.ndarray]:
        if self.render_mode is None:
            import warnings

            warnings.warn("render() without render_mode='rgb_array' returns None")
            return None
        if self.sim is None:
            raise RuntimeError("render() before reset()")
        return self.sim.render_slice(axis="z")

    def close(self) -> None:
        pass

    # -- internals ------------------------------------------------------
    def _action_array(self, actions: Any) -> np.ndarray:
        """The ``(N, 5)`` float64 actions of a step's dict, checked."""
        if not isinstance(actions, Mapping):
            raise ValueError(
                "actions: expected a dict of agent name to action "
                f"({', '.join(self.possible_agents)}), got {type(actions).__name__}"
            )
        unknown = [k for k in actions if k not in self._index]
        if unknown:
            raise ValueError(
                f"actions: unknown agent {unknown[0]!r}; the agents are {', '.join(self.possible_agents)}"
            )
        n = len(self.possible_agents)
        act = np.zeros((n, ACTION_LEN))
        missing = [a for a in self.agents if a not in actions]
        if missing and (self.controller in ("none", "residual") or len(actions) > 0):
            raise ValueError(f"actions: no action for {missing[0]} (every live agent needs one)")
        for a, x in actions.items():
            try:
                v = np.asarray(x, dtype=np.float64)
            except (TypeError, ValueError):
                raise ValueError(f"action of {a}: expected {ACTION_LEN} numbers, got {x!r}") from None
            if v.shape != (ACTION_LEN,):
                raise ValueError(f"action of {a}: expected shape ({ACTION_LEN},), got {v.shape}")
            if not np.all(np.isfinite(v)):
                raise ValueError(f"action of {a}: expected {ACTION_LEN} finite numbers, got {x!r}")
            act[self._index[a]] = v
        return act

    def _obs_dict(self, obs: np.ndarray) -> Dict[str, np.ndarray]:
        return {a: obs[i] for i, a in enumerate(self.possible_agents)}

    def _infos(self, t: float, error_norm: float, modes) -> Dict[str, dict]:
        return {
            a: {"t": t, "error_norm": error_norm, "mode": int(modes[i])}
            for i, a in enumerate(self.possible_agents)
        }


class CoverageVecEnv(_Spaces):
    """``num_envs`` coverage environments stepped together in Rust.

    ``CoverageVecEnv(scene, num_envs=16, controller="none", backend="cpu",
    seed=None, **options)`` takes ``CoverageEnv``'s options (``t_max``,
    ``max_steps``, ``patch``, ``max_neighbours``, ``effort_weight``,
    ``reward_scale``, ``position_sigma``, ``yaw_sigma_deg``) and
    ``auto_reset=True``.

    - ``reset(seed=None, perturb=True)`` → ``obs`` ``(B, N, D)`` float32;
      sub-environment ``b`` is seeded ``seed + b`` (default: the
      constructor's ``seed``, else fresh ones).
    - ``step(actions)`` with ``actions`` ``(B, N, 5)`` → ``obs, rewards
      (B, N), terminated (B,), truncated (B,), infos``. A sub-environment
      whose episode ended is reset at once (only it): ``obs`` is then its new
      episode's first observation and ``infos["final_obs"]`` ``(B, N, D)``
      holds the last one (``None`` when no episode ended). ``infos`` also
      has ``t``, ``error_norm`` ``(B,)``, ``mode`` ``(B, N)`` (codes into
      ``covsim.MODES``) and ``command`` ``(B, N, 6)`` of the step's end.
    - ``state()`` → ``(B, S)``; ``sims`` the ``covsim.Simulation`` of each.
    - ``to_sb3()``: a stable-baselines3 ``VecEnv`` of ``B·N`` slots.

    The step runs every sub-environment on every core with the GIL
    released, and assembles the observations in Rust. With
    ``backend="gpu"`` all fields are members of one GPU batch on one context:
    the queries of every sub-environment go into one submission per round
    (2 per step whatever ``num_envs``), each sub-environment giving the bits
    of its own ``CoverageEnv(backend="gpu")``.
    """

    def __init__(
        self,
        scene: Union[str, "Scene", Any],
        num_envs: int = 16,
        controller: str = "none",
        backend: str = "cpu",
        seed: Optional[int] = None,
        *,
        t_max: Optional[float] = None,
        max_steps: Optional[int] = None,
        patch: int = 5,
        max_neighbours: Optional[int] = None,
        effort_weight: float = 0.0,
        reward_scale: float = 1.0,
        position_sigma: float = 1.0,
        yaw_sigma_deg: float = 10.0,
        auto_reset: bool = True,
    ) -> None:
        self.base_scene: Scene = scene if isinstance(scene, Scene) else Scene.from_file(scene)
        if seed is not None and not isinstance(seed, (int, np.integer)):
            raise ValueError(f"seed: expected an integer, got {seed!r}")
        self._core = _core(self.base_scene, num_envs, controller, backend, t_max, max_steps, patch,
                           max_neighbours, effort_weight, reward_scale, position_sigma,
                           yaw_sigma_deg, bool(auto_reset))
        self.seed = None if seed is None else int(seed) % 2**64
        self._init_spaces()
        self.num_envs: int = self._core.num_envs
        self.n_agents: int = self._core.n_agents
        self.possible_agents: List[str] = [f"uav_{i}" for i in range(self.n_agents)]
        self.observation_space = self.single_observation_space
        self.action_space = self.single_action_space
        self.render_mode = None
        self._started = False

    @property
    def sims(self) -> List[Optional[Simulation]]:
        """Each sub-environment's current ``covsim.Simulation``."""
        return self._core.sims

    def reset(self, seed: Optional[int] = None, perturb: bool = True) -> np.ndarray:
        if seed is None and not self._started:
            seed = self.seed
        if seed is not None and not isinstance(seed, (int, np.integer)):
            raise ValueError(f"seed: expected an integer, got {seed!r}")
        self._started = True
        return self._core.reset(None if seed is None else int(seed) % 2**64, bool(perturb))

    def step(self, actions) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        if not self._started:
            raise RuntimeError("step() before reset()")
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(
                f"actions: expected a ({self.num_envs}, {self.n_agents}, {ACTION_LEN}) array of numbers"
            ) from None
        a = np.ascontiguousarray(a)
        if a.shape != (self.num_envs, self.n_agents, ACTION_LEN):
            raise ValueError(
                f"actions: expected shape ({self.num_envs}, {self.n_agents}, {ACTION_LEN}), got {a.shape}"
            )
        obs, rew, term, trunc, final, infos = self._core.step(a)
        infos["final_obs"] = final
        return obs, rew, term, trunc, infos

    def state(self) -> np.ndarray:
        return self._core.state()

    def to_sb3(self):
        """This environment as a stable-baselines3 ``VecEnv`` of ``B·N``
        policy slots (``covsim.sb3.SB3VecEnv``)."""
        from .sb3 import SB3VecEnv

        return SB3VecEnv(self)

    def close(self) -> None:
        pass

    def __repr__(self) -> str:
        return (
            f"CoverageVecEnv({self.base_scene.source!r}, num_envs={self.num_envs}, "
            f"controller={self.controller!r}, backend={self.backend!r})"
        )
